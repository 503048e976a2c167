"""Tests of `pwoc3d predict` (`pwoc3d_keras/cli/predict.py`), in-process and once as the console script.

In-process runs share one loaded model (loading the checkpoint again would only
repeat the same work); the console-script test loads it for real.
"""

import os
import pathlib
import subprocess
import sys

import cv2
import numpy as np
import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.io.kitti_png import FLOW_OFFSET, FLOW_SCALE, read_kitti_disparity, read_kitti_flow
from pwoc3d_keras.io.sfl import read_sfl
from recipe import RECIPE


FRAMES = ("000.png", "001.png", "002.png")


@pytest.fixture(scope="module")
def checkpoint(recipe_checkpoint):
    return recipe_checkpoint("occ")


@pytest.fixture(scope="module")
def loaded_model(recipe_model):
    return recipe_model("occ")


@pytest.fixture
def shared_model(monkeypatch, loaded_model, checkpoint):
    import pwoc3d_keras.models

    def load(path, config=None, dtype_policy=None):
        assert path == checkpoint and config is None and dtype_policy == "float32"
        return loaded_model

    monkeypatch.setattr(pwoc3d_keras.models, "load_pwoc3d", load)
    return loaded_model


@pytest.fixture
def sequence(tmp_path):
    """A stereo sequence of three 64x128 frames cut from a recipe scene (two samples)."""
    crops = {"left": ("left_t0", "left_t1", "left_t0"), "right": ("right_t0", "right_t1", "right_t0")}
    for side, sources in crops.items():
        (tmp_path / "seq" / side).mkdir(parents=True)
        for offset, (frame, source) in enumerate(zip(FRAMES, sources)):
            image = cv2.imread(str(RECIPE / "inputs" / "scene200x333" / f"{source}.png"))
            column = 100 + 16 * offset
            cv2.imwrite(str(tmp_path / "seq" / side / frame), image[120:184, column : column + 128])
    return tmp_path / "seq"


def _expected(model, folder):
    from pwoc3d_keras.inference import ImageSamples, Predictor, discover_samples

    return Predictor(model).predict(ImageSamples(discover_samples([folder])))


def _tree(folder):
    return sorted(str(p.relative_to(folder)) for p in pathlib.Path(folder).rglob("*") if p.is_file())


@pytest.mark.large
def test_sequence_to_sfl_pictures_ply_and_kitti_submission(tmp_path, sequence, checkpoint, shared_model):
    out, sub = tmp_path / "out", tmp_path / "sub"
    argv = ["predict", checkpoint, str(sequence), "-o", str(out), "--batch-size", "2", "--visualize",
            "--kitti-submission", str(sub), "--ply", "--focal", "700", "--baseline", "0.5",
            "--principal-point", "64", "32"]
    assert main(argv) == 0
    expected = _expected(shared_model, sequence)
    for name, result in zip(("000", "001"), expected):
        np.testing.assert_allclose(read_sfl(out / f"{name}.sfl"), result["scene_flow"], rtol=1e-4, atol=1e-5)
        disparity = cv2.imread(str(sub / "disp_0" / f"{name}.png"), cv2.IMREAD_UNCHANGED) / 256.0
        np.testing.assert_allclose(disparity, np.maximum(result["scene_flow"][..., 2], 1 / 256), atol=0.5 / 256 + 1e-4)
        assert (out / f"{name}.ply").read_bytes().startswith(b"ply\n")
        assert (out / f"{name}_occlusion_right_t1.png").is_file()
        assert (out / f"{name}_overview.png").is_file()
    assert _tree(sub) == [f"{d}/{n}.png" for d in ("disp_0", "disp_1", "flow") for n in ("000", "001")]
    assert not [p for p in _tree(out) if ".tmp" in p]

    before = {p: (out / p).read_bytes() for p in _tree(out)}
    assert main(argv) == 2
    assert {p: (out / p).read_bytes() for p in _tree(out)} == before
    os.remove(out / "000.sfl")
    assert main(argv + ["--overwrite"]) == 0
    assert _tree(out) == sorted(before)


@pytest.mark.large
def test_a_later_failure_keeps_earlier_samples_and_removes_its_own(tmp_path, sequence, checkpoint, shared_model,
                                                                    monkeypatch, capsys):
    import pwoc3d_keras.inference.outputs as outputs

    real = outputs.write_kitti_submission

    def fail_on_second(root, name, scene_flow):
        if name == "001":
            raise OSError("disk full")
        real(root, name, scene_flow)

    monkeypatch.setattr(outputs, "write_kitti_submission", fail_on_second)
    out = tmp_path / "out"
    argv = ["predict", checkpoint, str(sequence), "-o", str(out), "--kitti-submission", str(tmp_path / "sub")]
    assert main(argv) == 1
    assert "001 failed: disk full" in capsys.readouterr().err
    assert _tree(out) == ["000.sfl"]
    assert _tree(tmp_path / "sub") == ["disp_0/000.png", "disp_1/000.png", "flow/000.png"]


def _bad_input(tmp_path, sequence, case):
    if case == "not an image":
        (sequence / "right" / "001.png").write_bytes(b"GIF89a but not really")
    elif case == "sizes differ":
        cv2.imwrite(str(sequence / "right" / "002.png"), np.zeros((64, 120, 3), np.uint8))
    elif case == "no such folder":
        return ["predict", "weights.keras", str(tmp_path / "nothing")]
    elif case == "ply without camera":
        return ["predict", "weights.keras", str(sequence), "--ply", "--focal", "700"]
    return ["predict", "weights.keras", str(sequence)]


@pytest.mark.multibackend
@pytest.mark.parametrize("case", ["not an image", "sizes differ", "no such folder", "ply without camera"])
def test_bad_input_exits_2_before_any_output(tmp_path, sequence, case, capsys):
    argv = _bad_input(tmp_path, sequence, case) + ["-o", str(tmp_path / "out"), "--kitti-submission",
                                                   str(tmp_path / "sub")]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert {"not an image": "001.png", "sizes differ": "(64, 120)", "no such folder": "nothing",
            "ply without camera": "--baseline"}[case] in error
    assert not (tmp_path / "out").exists() and not (tmp_path / "sub").exists()


@pytest.mark.multibackend
def test_missing_weights_exit_2_before_any_output(tmp_path, sequence, capsys):
    assert main(["predict", str(tmp_path / "absent.weights.h5"), str(sequence), "-o", str(tmp_path / "out")]) == 2
    assert "absent.weights.h5" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.large
def test_console_script_on_four_files(tmp_path, sequence, checkpoint):
    script = pathlib.Path(sys.executable).with_name("pwoc3d")
    files = [sequence / side / frame for frame in FRAMES[:2] for side in ("left", "right")]
    completed = subprocess.run(
        [str(script), "predict", checkpoint, *map(str, files), "-o", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=900, env={**os.environ},
    )
    assert completed.returncode == 0, completed.stderr
    assert _tree(tmp_path / "out") == ["000.sfl"]
    assert read_sfl(tmp_path / "out" / "000.sfl").shape == (64, 128, 4)


# KITTI 2015's two commonest frame sizes; neither is a multiple of 64, and they differ.
KITTI_SIZES = {"000000": (375, 1242), "000001": (370, 1224)}


@pytest.fixture(scope="module")
def small_model_file(tmp_path_factory):
    """A randomly initialised PWOC-3D kept small (narrow, no feature pyramid, search radius 1), saved as `.keras`."""
    from small_networks import small_model

    path = tmp_path_factory.mktemp("small_model") / "basic.keras"
    small_model("basic", search_range=1).save(path)
    return path


def _smooth_image(rng, height, width):
    """8-bit noise on a 16-pixel grid, upsampled bicubically: texture at every level of the pyramid."""
    coarse = rng.random((height // 16 + 2, width // 16 + 2, 3), dtype=np.float32)
    image = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    return np.clip(np.rint(image * 255), 0, 255).astype(np.uint8)


@pytest.mark.multibackend
@pytest.mark.large_under("jax")
def test_kitti_testing_folder_of_two_sizes_to_sfl_and_submission(tmp_path, small_model_file, capsys):
    rng = np.random.default_rng(0)
    testing = tmp_path / "kitti" / "testing"
    for side in ("image_2", "image_3"):
        (testing / side).mkdir(parents=True)
        for frame, (height, width) in KITTI_SIZES.items():
            for time in ("10", "11"):
                cv2.imwrite(str(testing / side / f"{frame}_{time}.png"), _smooth_image(rng, height, width))
    out, sub = tmp_path / "out", tmp_path / "sub"
    argv = ["predict", str(small_model_file), str(testing), "-o", str(out), "--batch-size", "2",
            "--kitti-submission", str(sub)]
    assert main(argv) == 0
    assert "wrote 2 samples" in capsys.readouterr().out
    names = [f"{frame}_10" for frame in KITTI_SIZES]
    # Two sizes make two batches of one at --batch-size 2; neither frame may be dropped.
    assert _tree(out) == [f"{name}.sfl" for name in names]
    assert _tree(sub) == [f"{d}/{n}.png" for d in ("disp_0", "disp_1", "flow") for n in names]
    for name, size in zip(names, KITTI_SIZES.values()):
        scene_flow = read_sfl(out / f"{name}.sfl")
        assert scene_flow.shape == size + (4,)
        for folder, channel in (("disp_0", 2), ("disp_1", 3)):
            disparity, valid = read_kitti_disparity(sub / folder / f"{name}.png")
            assert disparity.shape == size and valid.all(), folder
            # Dense submission: a disparity <= 0 is stored as the smallest valid one, 1/256 px.
            expected = np.clip(scene_flow[..., channel], 1 / 256, 65535 / 256)
            np.testing.assert_allclose(disparity, expected, rtol=0, atol=0.5 / 256 + 1e-6, err_msg=folder)
        flow, valid = read_kitti_flow(sub / "flow" / f"{name}.png")
        assert flow.shape == size + (2,) and valid.all()
        expected = np.clip(scene_flow[..., :2], -FLOW_OFFSET / FLOW_SCALE, (65535 - FLOW_OFFSET) / FLOW_SCALE)
        np.testing.assert_allclose(flow, expected, rtol=0, atol=0.5 / FLOW_SCALE + 1e-6)
