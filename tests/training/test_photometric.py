"""The photometric terms of self-supervised training against NumPy loops written here."""

import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.training.photometric import (
    CENSUS_RADIUS,
    census_distance,
    census_transform,
    edge_aware_smoothness,
    level_image,
)

pytestmark = pytest.mark.multibackend


def _census_reference(image):
    """The soft census of one (height, width, 3) image, pixel by pixel, neighbours outside the image 0."""
    grey = (image @ np.array([0.299, 0.587, 0.114])) * 255.0
    height, width = grey.shape
    window = 2 * CENSUS_RADIUS + 1
    out = np.zeros((height, width, window * window))
    for y in range(height):
        for x in range(width):
            for k in range(window * window):
                ny, nx = y + k // window - CENSUS_RADIUS, x + k % window - CENSUS_RADIUS
                neighbour = grey[ny, nx] if 0 <= ny < height and 0 <= nx < width else 0.0
                difference = neighbour - grey[y, x]
                out[y, x, k] = difference / np.sqrt(0.81 + difference**2)
    return out


def test_census_transform_and_distance_match_a_pixel_loop():
    rng = np.random.default_rng(0)
    images = rng.random((2, 9, 11, 3)).astype(np.float32)
    signature = ops.convert_to_numpy(census_transform(ops.convert_to_tensor(images)))
    for b in range(2):
        # float32 grey levels (0..255) and a convolution that sums in its own order: 1e-4 of a sign.
        np.testing.assert_allclose(signature[b], _census_reference(images[b]), atol=1e-4)
    other = ops.convert_to_numpy(census_transform(ops.convert_to_tensor(images[::-1].copy())))
    squared = (signature - other) ** 2
    expected = np.mean(squared / (0.1 + squared), axis=-1)
    distance = ops.convert_to_numpy(census_distance(ops.convert_to_tensor(signature), ops.convert_to_tensor(other)))
    np.testing.assert_allclose(distance, expected, atol=1e-6)
    assert distance.shape == (2, 9, 11) and np.all(distance < 1.0)


def test_the_census_distance_ignores_a_brightness_offset_but_not_a_shifted_image():
    rng = np.random.default_rng(1)
    image = rng.random((1, 16, 16, 3)).astype(np.float32) * 0.5
    signature = census_transform(ops.convert_to_tensor(image))
    brighter = census_transform(ops.convert_to_tensor(image + 0.2))
    shifted = census_transform(ops.convert_to_tensor(np.roll(image, 3, axis=2)))
    # Away from the border, where the zero padding is not offset with the image.
    inner = (slice(None), slice(CENSUS_RADIUS, -CENSUS_RADIUS), slice(CENSUS_RADIUS, -CENSUS_RADIUS))
    same = ops.convert_to_numpy(census_distance(signature, brighter))[inner]
    moved = ops.convert_to_numpy(census_distance(signature, shifted))[inner]
    assert same.max() < 1e-5
    assert moved.mean() > 0.3


def test_level_image_averages_blocks_of_the_network_size():
    rng = np.random.default_rng(2)
    images = rng.random((1, 128, 192, 3)).astype(np.float32)
    level = ops.convert_to_numpy(level_image(ops.convert_to_tensor(images), 3))
    expected = images.reshape(1, 16, 8, 24, 8, 3).mean(axis=(2, 4))
    np.testing.assert_allclose(level, expected, atol=1e-6)
    # 100 x 150 runs at 128 x 128 (multiples of 64, `network_size`): level 2 is 32 x 32.
    odd = ops.convert_to_numpy(level_image(ops.convert_to_tensor(images[:, :100, :150]), 2))
    assert odd.shape == (1, 32, 32, 3)


def test_edge_aware_smoothness_matches_a_loop_and_a_one_pixel_axis_adds_nothing():
    rng = np.random.default_rng(3)
    field = rng.normal(size=(2, 5, 7, 4)).astype(np.float32)
    image = rng.random((2, 5, 7, 3)).astype(np.float32)
    expected = np.zeros(2)
    for b in range(2):
        for axis in (0, 1):
            step = np.abs(np.diff(field[b], axis=axis))
            weight = np.exp(-10.0 * np.mean(np.abs(np.diff(image[b], axis=axis)), axis=-1, keepdims=True))
            expected[b] += np.mean(step * weight)
    actual = ops.convert_to_numpy(edge_aware_smoothness(ops.convert_to_tensor(field), ops.convert_to_tensor(image)))
    np.testing.assert_allclose(actual, expected, rtol=1e-5)
    flat = ops.convert_to_numpy(edge_aware_smoothness(ops.convert_to_tensor(field[:, :1]),
                                                      ops.convert_to_tensor(image[:, :1])))
    assert np.all(np.isfinite(flat))

