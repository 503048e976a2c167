"""KITTI error maps against bins worked out by hand from n = min(E / 3, 20 E / |gt|)."""

import numpy as np
import pytest

from pwoc3d_keras.visualization.error_maps import (
    disparity_error_image,
    disparity_outlier_image,
    flow_error_image,
    flow_outlier_image,
)

# Devkit LC table colours of the bins used below.
BIN_0 = (49, 54, 149)  # [0, 1/16)
BIN_1 = (69, 117, 180)  # [1/16, 1/8)
BIN_4 = (224, 243, 248)  # [1/2, 1)
BIN_5 = (254, 224, 144)  # [1, 2)
BIN_9 = (165, 0, 38)  # [16, inf)
RED = (215, 48, 39)
BLUE = (69, 117, 180)


def _colors(image):
    return [tuple(int(c) for c in pixel) for pixel in image.reshape(-1, 3)]


def test_disparity_error_bins():
    gt = np.array([[100.0, 100.0, 100.0, 100.0, 0.0, 50.0]])
    estimate = gt + np.array([[0.0, 3.0, 6.0, 100.0, 0.3, 99.0]])
    valid = np.array([[1, 1, 1, 1, 1, 0]], dtype=np.float32)
    # n: 0; min(1, 0.6) = 0.6; min(2, 1.2) = 1.2; min(33.3, 20) = 20; |gt| = 0 -> 0.1; invalid.
    assert _colors(disparity_error_image(estimate, gt, valid)) == [BIN_0, BIN_4, BIN_5, BIN_9, BIN_1, (0, 0, 0)]


def test_flow_error_uses_vector_norms():
    gt = np.array([[[0.0, 0.0], [30.0, 40.0]]])
    estimate = gt + np.array([[[3.0, 4.0], [0.0, 3.0]]])
    # E = 5, |gt| = 0 -> n = 5/3; E = 3, |gt| = 50 -> min(1, 1.2) = 1.
    assert _colors(flow_error_image(estimate, gt, np.ones((1, 2), bool))) == [BIN_5, BIN_5]


def test_dilation_paints_only_invalid_neighbours():
    gt = np.full((5, 5), 10.0)
    estimate = gt.copy()
    estimate[2, 3] += 100.0
    valid = np.zeros((5, 5), bool)
    valid[2, 2] = valid[2, 3] = True
    image = disparity_error_image(estimate, gt, valid, dilate=True)
    assert tuple(image[2, 2]) == BIN_0 and tuple(image[2, 3]) == BIN_9
    painted = image.any(axis=-1)
    expected = np.zeros((5, 5), bool)
    expected[1:4, 1:5] = True
    np.testing.assert_array_equal(painted, expected)


def test_outlier_maps_follow_the_kitti_rule():
    gt = np.array([[10.0, 100.0, 10.0, 10.0]])
    estimate = gt + np.array([[4.0, 4.0, 2.0, 9.0]])
    valid = np.array([[True, True, True, False]])
    # 4 > 3 and 4 > 0.5: outlier; 4 <= 5 % of 100: inlier; 2 <= 3: inlier; invalid black.
    assert _colors(disparity_outlier_image(estimate, gt, valid)) == [RED, BLUE, BLUE, (0, 0, 0)]
    flow_gt = np.stack([gt, np.zeros_like(gt)], axis=-1)
    flow = np.stack([estimate, np.zeros_like(gt)], axis=-1)
    assert _colors(flow_outlier_image(flow, flow_gt, valid)) == [RED, BLUE, BLUE, (0, 0, 0)]


def test_nan_is_allowed_only_where_invalid():
    gt = np.array([[np.nan, 1.0]])
    image = disparity_error_image(np.ones((1, 2)), gt, np.array([[False, True]]))
    assert not image[0, 0].any()
    with pytest.raises(ValueError, match="NaN"):
        disparity_error_image(np.array([[np.nan, 1.0]]), np.ones((1, 2)), np.ones((1, 2)))


def test_mismatched_shapes_are_named():
    with pytest.raises(ValueError, match=r"\(2, 2\).*\(2, 3\)"):
        disparity_error_image(np.ones((2, 2)), np.ones((2, 3)), np.ones((2, 2)))
    with pytest.raises(ValueError, match=r"valid.*\(2, 2\)"):
        flow_error_image(np.ones((2, 2, 2)), np.ones((2, 2, 2)), np.ones((2, 3)))
