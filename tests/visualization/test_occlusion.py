"""Occlusion masks as grey images, and the captioned tile of the three."""

import numpy as np
import pytest

from pwoc3d_keras.visualization.layout import GAP
from pwoc3d_keras.visualization.occlusion import occlusion_tile, occlusion_to_image


def test_mask_maps_to_grey_with_visible_white():
    image = occlusion_to_image(np.array([[0.0, 0.5, 1.0]]))
    assert image.dtype == np.uint8 and image.shape == (1, 3, 3)
    np.testing.assert_array_equal(image[0], [[0, 0, 0], [128, 128, 128], [255, 255, 255]])


@pytest.mark.parametrize("value", [-0.1, 1.5, np.nan])
def test_values_outside_the_unit_interval_are_rejected(value):
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        occlusion_to_image(np.array([[0.5, value]]))


def test_tile_places_the_three_masks_side_by_side():
    occlusion = np.zeros((20, 30, 3))
    occlusion[..., 1] = 1.0
    tile = occlusion_tile(occlusion)
    assert tile.shape[1] == GAP + 3 * (30 + GAP)
    bottom = tile.shape[0] - GAP - 1
    middle = GAP + 30 + GAP + 15
    assert tuple(tile[bottom, middle]) == (255, 255, 255)
    assert tuple(tile[bottom, GAP + 15]) == (0, 0, 0)
