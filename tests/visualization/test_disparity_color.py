"""Disparity colours: the KITTI devkit map rebuilt with np.interp, OpenCV maps, shared scale."""

import cv2
import numpy as np
import pytest

from pwoc3d_keras.visualization.disparity_color import disparity_pair_to_color, disparity_to_color

# Devkit nodes (RGB) and their positions: cumulative 114, 185, 114, 174, 114, 185, 114 of 1000.
NODES = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 0, 1], [0, 1, 0], [0, 1, 1], [1, 1, 0], [1, 1, 1]])
POSITIONS = np.array([0, 114, 299, 413, 587, 701, 886, 1000]) / 1000


def test_nodes_are_hit_exactly():
    disparity = (POSITIONS[1:] * 1000)[None, :]
    colors = disparity_to_color(disparity, max_disparity=1000)
    np.testing.assert_array_equal(colors[0], NODES[1:] * 255)


def test_matches_piecewise_linear_interpolation():
    values = np.random.default_rng(0).uniform(0.01, 1.0, size=(8, 16))
    expected = np.stack([np.interp(values, POSITIONS, NODES[:, c]) for c in range(3)], axis=-1)
    colors = disparity_to_color(values, max_disparity=1.0).astype(int)
    assert np.max(np.abs(colors - np.floor(255 * expected))) <= 1


def test_unknown_is_black_and_default_scale_is_the_largest_known():
    colors = disparity_to_color(np.array([[0.0, -1.0, np.nan, 5.0]]))
    assert not colors[0, :3].any()
    assert tuple(colors[0, 3]) == (255, 255, 255)


def test_values_above_the_scale_saturate():
    assert tuple(disparity_to_color(np.array([[50.0]]), max_disparity=10)[0, 0]) == (255, 255, 255)


def test_opencv_colormap_matches_apply_color_map():
    values = np.linspace(1, 64, 64).reshape(8, 8)
    grey = np.round(255 * values / 64).astype(np.uint8)
    expected = cv2.cvtColor(cv2.applyColorMap(grey, cv2.COLORMAP_MAGMA), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(disparity_to_color(values, colormap=cv2.COLORMAP_MAGMA), expected)


def test_pair_shares_one_scale():
    d0 = np.array([[10.0, 0.0]])
    d1 = np.array([[20.0, 10.0]])
    c0, c1 = disparity_pair_to_color(d0, d1)
    assert tuple(c1[0, 0]) == (255, 255, 255)
    np.testing.assert_array_equal(c0[0, 0], c1[0, 1])
    np.testing.assert_array_equal(c0[0, 0], disparity_to_color(np.array([[10.0]]), 20.0)[0, 0])


def test_pair_with_different_grids_is_rejected():
    with pytest.raises(ValueError, match=r"\(2, 2\).*\(2, 3\)"):
        disparity_pair_to_color(np.ones((2, 2)), np.ones((2, 3)))


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match=r"\(height, width\)"):
        disparity_to_color(np.ones((2, 2, 1)))
    with pytest.raises(ValueError, match="max_disparity"):
        disparity_to_color(np.ones((2, 2)), max_disparity=0)
    with pytest.raises(ValueError, match="colormap"):
        disparity_to_color(np.ones((2, 2)), colormap="jet")
