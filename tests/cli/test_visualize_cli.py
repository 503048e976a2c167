"""Tests of `pwoc3d visualize` (`pwoc3d_keras/cli/visualize.py`)."""

import os

import cv2
import numpy as np
import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.io.sfl import write_sfl
from pwoc3d_keras.visualization import disparity_pair_to_color, flow_to_color


@pytest.fixture
def stored(tmp_path):
    rng = np.random.default_rng(6)
    shape = (16, 24)
    scene_flow = np.stack(
        [rng.normal(0, 4, shape), rng.normal(0, 2, shape), rng.uniform(1, 30, shape), rng.uniform(1, 30, shape)],
        axis=-1,
    ).astype(np.float32)
    write_sfl(tmp_path / "frame.sfl", scene_flow)
    truth = scene_flow + rng.normal(0, 3, scene_flow.shape).astype(np.float32)
    truth[::2, :, 2:] = 0  # sparse disparity, as in KITTI
    write_sfl(tmp_path / "truth.sfl", truth)
    cv2.imwrite(str(tmp_path / "left.png"), rng.integers(0, 255, shape + (3,), dtype=np.uint8))
    return tmp_path, scene_flow


def _read_rgb(path):
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def test_writes_flow_disparities_and_overview(stored):
    folder, _ = stored
    assert main(["visualize", str(folder / "frame.sfl"), "-o", str(folder / "out")]) == 0
    assert sorted(os.listdir(folder / "out")) == ["frame_d0.png", "frame_d1.png", "frame_flow.png",
                                                  "frame_overview.png"]


def test_scales_from_the_command_line_are_used(stored):
    folder, scene_flow = stored
    argv = ["visualize", str(folder / "frame.sfl"), "-o", str(folder / "out"), "--max-flow", "2.5",
            "--max-disparity", "80", "--images", str(folder / "left.png")]
    assert main(argv) == 0
    np.testing.assert_array_equal(_read_rgb(folder / "out" / "frame_flow.png"), flow_to_color(scene_flow[..., :2], 2.5))
    d0, d1 = disparity_pair_to_color(scene_flow[..., 2], scene_flow[..., 3], 80)
    np.testing.assert_array_equal(_read_rgb(folder / "out" / "frame_d1.png"), d1)
    assert not np.array_equal(d1, disparity_pair_to_color(scene_flow[..., 2], scene_flow[..., 3])[1])


def test_ground_truth_adds_kitti_error_maps(stored):
    folder, _ = stored
    argv = ["visualize", str(folder / "frame.sfl"), "-o", str(folder / "out"), "--ground-truth",
            str(folder / "truth.sfl")]
    assert main(argv) == 0
    names = set(os.listdir(folder / "out"))
    assert {"frame_outliers.png", "frame_error_flow.png", "frame_error_d0.png", "frame_error_d1.png"} <= names


def test_existing_pictures_are_kept_without_overwrite(stored):
    folder, _ = stored
    argv = ["visualize", str(folder / "frame.sfl"), "-o", str(folder / "out")]
    assert main(argv) == 0
    (folder / "out" / "frame_flow.png").write_bytes(b"mine")
    assert main(argv) == 2
    assert (folder / "out" / "frame_flow.png").read_bytes() == b"mine"
    assert main(argv + ["--overwrite"]) == 0
    assert (folder / "out" / "frame_flow.png").read_bytes() != b"mine"


@pytest.mark.parametrize("extra, message", [
    (["--ground-truth", "wrong.sfl"], "(8, 24)"),
    (["--images", "left.png", "left.png"], "one file per FILE.sfl"),
    (["--max-flow", "0"], "--max-flow must be positive"),
    (["--images", "absent.png"], "absent.png"),
])
def test_bad_input_exits_2_and_writes_nothing(stored, capsys, extra, message):
    folder, scene_flow = stored
    write_sfl(folder / "wrong.sfl", scene_flow[:8])
    extra = [str(folder / arg) if arg.endswith((".sfl", ".png")) else arg for arg in extra]
    assert main(["visualize", str(folder / "frame.sfl"), "-o", str(folder / "out"), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (folder / "out").exists()
