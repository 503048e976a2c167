"""Occlusion masks as grey images, and the captioned tile of the three."""

import numpy as np
import pytest

from pwoc3d_keras.visualization.layout import GAP
from pwoc3d_keras.visualization.occlusion import occlusion_tile, occlusion_to_image, range_caption, stretched_range


def test_mask_maps_to_grey_with_visible_white():
    image = occlusion_to_image(np.array([[0.0, 0.5, 1.0]]))
    assert image.dtype == np.uint8 and image.shape == (1, 3, 3)
    np.testing.assert_array_equal(image[0], [[0, 0, 0], [128, 128, 128], [255, 255, 255]])


@pytest.mark.parametrize("value", [-0.1, 1.5, np.nan])
def test_values_outside_the_unit_interval_are_rejected(value):
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        occlusion_to_image(np.array([[0.5, value]]))


def test_a_range_maps_its_low_end_to_black_and_its_high_end_to_white():
    image = occlusion_to_image(np.array([[0.86, 0.88, 0.90, 0.95]]), value_range=(0.86, 0.90))
    np.testing.assert_array_equal(image[0, :, 0], [0, 128, 255, 255])
    # A range of zero width (a constant mask) is mid grey, not a division by zero.
    assert (occlusion_to_image(np.full((2, 2), 0.88), value_range=(0.88, 0.88)) == 128).all()


def test_the_stretched_range_leaves_out_the_extreme_pixels():
    mask = np.linspace(0.86, 0.90, 1000).reshape(10, 100)
    mask[0, 0], mask[0, 1] = 0.0, 1.0
    low, high = stretched_range(mask)
    assert 0.86 <= low < 0.861 and 0.899 < high <= 0.90


@pytest.mark.parametrize("low, high, text", [
    (0.861, 0.902, "visible in right t, 0.861-0.902"),
    (0.0, 1.0, "visible in right t, 0.00-1.00"),
    (0.99991, 0.99998, "visible in right t, 0.999910-0.999980"),
    (0.5, 0.5, "visible in right t, 0.50-0.50"),
])
def test_the_caption_prints_the_range_with_two_significant_digits_of_its_width(low, high, text):
    assert range_caption("visible in right t", (low, high)) == text


def test_tile_places_the_three_masks_side_by_side_each_on_its_own_range():
    occlusion = np.zeros((20, 30, 3))
    # Left half darker than the right in each mask, on three different scales.
    for channel, (low, high) in enumerate([(0.0, 1.0), (0.86, 0.90), (0.9990, 0.9999)]):
        occlusion[:, :15, channel], occlusion[:, 15:, channel] = low, high
    tile = occlusion_tile(occlusion)
    assert tile.shape[1] == GAP + 3 * (30 + GAP)
    bottom = tile.shape[0] - GAP - 1
    for channel in range(3):
        start = GAP + channel * (30 + GAP)
        assert tuple(tile[bottom, start + 2]) == (0, 0, 0)
        assert tuple(tile[bottom, start + 27]) == (255, 255, 255)
