"""Tests of `pwoc3d_keras/io/kitti_submission.py`, decoding by the benchmark's rule written out here.

KITTI devkit: disparity = value / 256 with 0 invalid; flow from file-order
channels R, G, B: u = (R - 2**15) / 64, v = (G - 2**15) / 64, valid = B > 0.
"""

import cv2
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.kitti_submission import write_kitti_submission


def _decode_disparity(path):
    value = cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float64)
    return value / 256.0, value > 0


def _decode_flow(path):
    red_green_blue = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[..., ::-1].astype(np.float64)
    return (red_green_blue[..., :2] - 2**15) / 64.0, red_green_blue[..., 2] > 0


@pytest.fixture
def scene_flow():
    rng = np.random.default_rng(3)
    shape = (5, 7)
    u, v = rng.uniform(-300, 300, shape), rng.uniform(-50, 50, shape)
    d0, d1 = rng.uniform(0.5, 200, shape), rng.uniform(0.5, 200, shape)
    return np.stack([u, v, d0, d1], axis=-1).astype(np.float32)


def test_tree_decodes_to_input_within_quantisation(tmp_path, scene_flow):
    write_kitti_submission(tmp_path, "000007_10", scene_flow)
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png")) == [
        "disp_0/000007_10.png",
        "disp_1/000007_10.png",
        "flow/000007_10.png",
    ]
    for folder, channel in (("disp_0", 2), ("disp_1", 3)):
        disparity, valid = _decode_disparity(tmp_path / folder / "000007_10.png")
        assert valid.all()
        np.testing.assert_allclose(disparity, scene_flow[..., channel], rtol=0, atol=0.5 / 256 + 1e-5)
    flow, valid = _decode_flow(tmp_path / "flow" / "000007_10.png")
    assert valid.all()
    np.testing.assert_allclose(flow, scene_flow[..., :2], rtol=0, atol=0.5 / 64 + 1e-5)


def test_non_positive_disparity_stays_valid(tmp_path, scene_flow):
    scene_flow[0, 0, 2] = 0.0
    scene_flow[0, 1, 3] = -4.0
    write_kitti_submission(tmp_path, "000000_10", scene_flow)
    d0, valid0 = _decode_disparity(tmp_path / "disp_0" / "000000_10.png")
    d1, valid1 = _decode_disparity(tmp_path / "disp_1" / "000000_10.png")
    assert valid0.all() and valid1.all()
    assert d0[0, 0] == 1 / 256 and d1[0, 1] == 1 / 256


def test_zero_flow_is_still_valid(tmp_path, scene_flow):
    scene_flow[..., :2] = 0.0
    write_kitti_submission(tmp_path, "000001_10", scene_flow)
    flow, valid = _decode_flow(tmp_path / "flow" / "000001_10.png")
    assert valid.all() and not flow.any()


@pytest.mark.parametrize("name", ["", "..", "a/b"])
def test_bad_name(tmp_path, scene_flow, name):
    with pytest.raises(FormatError, match="frame name"):
        write_kitti_submission(tmp_path, name, scene_flow)


def test_bad_input_writes_nothing(tmp_path, scene_flow):
    with pytest.raises(FormatError, match=r"\(5, 7, 2\)"):
        write_kitti_submission(tmp_path, "000000_10", scene_flow[..., :2])
    scene_flow[2, 2, 0] = np.nan
    with pytest.raises(FormatError, match="non-finite"):
        write_kitti_submission(tmp_path, "000000_10", scene_flow)
    assert list(tmp_path.iterdir()) == []
