"""Tests of `pwoc3d_keras/inference/outputs.py`: files decode to the result, failures leave nothing."""

import os

import cv2
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.reconstruction import StereoCalibration, scene_flow_to_3d
from pwoc3d_keras.inference import OutputOptions, existing_files, planned_files, write_outputs
from pwoc3d_keras.io.sfl import read_sfl

CALIBRATION = StereoCalibration(focal=50.0, principal_point=(9.5, 5.5), baseline=0.5)


@pytest.fixture
def sample():
    rng = np.random.default_rng(4)
    shape = (12, 20)
    images = {"left_t0": rng.uniform(0, 1, shape + (3,)).astype(np.float32)}
    scene_flow = np.stack(
        [rng.uniform(-30, 30, shape), rng.uniform(-5, 5, shape), rng.uniform(1, 60, shape), rng.uniform(-2, 60, shape)],
        axis=-1,
    ).astype(np.float32)
    occlusion = rng.uniform(0, 1, (3, 5, 3)).astype(np.float32)
    return images, {"scene_flow": scene_flow, "occlusion": occlusion}


def _options(tmp_path, **kwargs):
    return OutputOptions(str(tmp_path / "out"), **kwargs)


def test_sfl_decodes_to_the_result(tmp_path, sample):
    images, result = sample
    written = write_outputs(_options(tmp_path), "frame", images, result)
    assert written == [str(tmp_path / "out" / "frame.sfl")]
    np.testing.assert_array_equal(read_sfl(written[0]), result["scene_flow"])


def test_kitti_submission_decodes_within_quantisation(tmp_path, sample):
    images, result = sample
    write_outputs(_options(tmp_path, kitti_submission=str(tmp_path / "sub")), "000000_10", images, result)
    scene_flow = result["scene_flow"]
    # KITTI devkit decoding: disparity = value / 256; flow = (R or G - 2**15) / 64, file order BGR.
    for folder, channel in (("disp_0", 2), ("disp_1", 3)):
        value = cv2.imread(str(tmp_path / "sub" / folder / "000000_10.png"), cv2.IMREAD_UNCHANGED) / 256.0
        np.testing.assert_allclose(value, np.maximum(scene_flow[..., channel], 1 / 256), atol=0.5 / 256 + 1e-6)
    bgr = cv2.imread(str(tmp_path / "sub" / "flow" / "000000_10.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
    np.testing.assert_allclose((bgr[..., 2:0:-1] - 2**15) / 64.0, scene_flow[..., :2], atol=0.5 / 64 + 1e-6)
    assert np.all(bgr[..., 0] == 1)


def test_point_cloud_keeps_the_valid_points(tmp_path, sample):
    images, result = sample
    options = _options(tmp_path, calibration=CALIBRATION)
    write_outputs(options, "frame", images, result)
    data = (tmp_path / "out" / "frame.ply").read_bytes()
    header = data[: data.index(b"end_header\n")].decode()
    expected = scene_flow_to_3d(result["scene_flow"], 50.0, 0.5, (9.5, 5.5))["valid"].sum()
    assert 0 < expected < result["scene_flow"].shape[0] * result["scene_flow"].shape[1]
    assert f"element vertex {expected}" in header


def test_pictures_are_the_planned_files(tmp_path, sample):
    images, result = sample
    options = _options(tmp_path, visualize=True)
    written = write_outputs(options, "frame", images, result)
    assert sorted(os.listdir(tmp_path / "out")) == sorted(os.path.basename(p) for p in written)
    assert {"frame_flow.png", "frame_d0.png", "frame_d1.png", "frame_occlusion_left_t1.png",
            "frame_overview.png"} <= set(os.listdir(tmp_path / "out"))
    no_occlusion = planned_files(options, "frame", occlusion=False)
    assert not any("occlusion" in path for path in no_occlusion)


def test_existing_files_lists_what_would_be_replaced(tmp_path, sample):
    images, result = sample
    options = _options(tmp_path, kitti_submission=str(tmp_path / "sub"))
    assert existing_files(options, ["frame", "other"], occlusion=True) == []
    write_outputs(options, "frame", images, result)
    assert existing_files(options, ["frame", "other"], occlusion=True) == planned_files(options, "frame", True)


def test_a_failing_sample_leaves_none_of_its_files(tmp_path, sample):
    images, result = sample
    result["scene_flow"][0, 0, 0] = np.nan  # the submission refuses it, after the .sfl and pictures
    options = _options(tmp_path, visualize=True, kitti_submission=str(tmp_path / "sub"))
    with pytest.raises(FormatError, match="non-finite"):
        write_outputs(options, "frame", images, result)
    assert os.listdir(tmp_path / "out") == []
