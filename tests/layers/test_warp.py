"""Tests of `pwoc3d_keras.layers.warp` against OpenCV and finite differences.

The reference sampler is `cv2.remap` with bilinear interpolation and a
replicated border, which is what the authors' `dense_image_warp` computes.
"""

import cv2
import keras
import numpy as np
import pytest
from keras import ops

from backend_gradients import central_differences, gradient
from pwoc3d_keras.constants import ESTIMATE_SCALE
from pwoc3d_keras.layers.warp import SceneFlowWarp, bilinear_warp
from round_trip import assert_layer_round_trips

pytestmark = pytest.mark.multibackend

# cv2.remap rounds each sampling position to a multiple of 1 / INTER_TAB_SIZE px.
REMAP_STEP = 1.0 / 32
# cv2.remap samples at most four channels per call.
REMAP_CHANNELS = 4

BATCH, HEIGHT, WIDTH, CHANNELS = 2, 7, 11, 6


def _remap(image, x, y):
    """`cv2.remap` of `image` (batch, height, width, channels) at x, y (batch, height, width)."""
    out = np.empty_like(image)
    for b in range(image.shape[0]):
        for start in range(0, image.shape[-1], REMAP_CHANNELS):
            group = np.ascontiguousarray(image[b, ..., start : start + REMAP_CHANNELS])
            sampled = cv2.remap(
                group, x[b].astype(np.float32), y[b].astype(np.float32),
                cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE,
            )
            # cv2 drops the channel axis of a one-channel image.
            out[b, ..., start : start + REMAP_CHANNELS] = sampled.reshape(group.shape)
    return out


def _grid(shape):
    """Pixel coordinates x, y of a (batch, height, width) grid."""
    y, x = np.mgrid[0 : shape[1], 0 : shape[2]].astype(np.float64)
    return np.broadcast_to(x, shape), np.broadcast_to(y, shape)


def _warp(image, dx, dy):
    tensors = [ops.convert_to_tensor(np.asarray(a, dtype=np.float32)) for a in (image, dx, dy)]
    return ops.convert_to_numpy(bilinear_warp(*tensors))


def _far_outside(dx, dy):
    """Send whole rows and columns of `dx, dy` well beyond every border, in place."""
    dx[:, 0, :], dx[:, 1, :] = -3 * WIDTH, 3 * WIDTH
    dy[:, :, 0], dy[:, :, 1] = -3 * HEIGHT, 3 * HEIGHT


def test_matches_remap_at_positions_remap_represents_exactly():
    rng = np.random.default_rng(0)
    image = rng.random((BATCH, HEIGHT, WIDTH, CHANNELS), dtype=np.float32)
    dx, dy = rng.integers(-4 * 32, 4 * 32, size=(2, BATCH, HEIGHT, WIDTH)) * REMAP_STEP
    _far_outside(dx, dy)
    x, y = _grid(dx.shape)
    np.testing.assert_allclose(_warp(image, dx, dy), _remap(image, x + dx, y + dy), atol=1e-5)


def test_matches_remap_within_its_position_rounding():
    rng = np.random.default_rng(1)
    image = rng.random((BATCH, HEIGHT, WIDTH, CHANNELS), dtype=np.float32)
    dx, dy = rng.uniform(-4.0, 4.0, size=(2, BATCH, HEIGHT, WIDTH))
    _far_outside(dx, dy)
    x, y = _grid(dx.shape)
    # Moving a bilinear sample by up to half a step along x and y changes it by
    # at most half a step times the largest neighbour difference along each.
    slope_x = np.abs(np.diff(image, axis=2)).max()
    slope_y = np.abs(np.diff(image, axis=1)).max()
    tolerance = REMAP_STEP / 2 * (slope_x + slope_y) + 1e-5
    expected = _remap(image, x + dx, y + dy)
    np.testing.assert_allclose(_warp(image, dx, dy), expected, rtol=0, atol=tolerance)


def test_zero_displacement_is_the_identity():
    image = np.random.default_rng(2).random((BATCH, HEIGHT, WIDTH, CHANNELS), dtype=np.float32)
    zeros = np.zeros((BATCH, HEIGHT, WIDTH))
    np.testing.assert_allclose(_warp(image, zeros, zeros), image, atol=1e-6)


# Where each mode samples, from (u, v, d0, d1) in the level's pixels.
SAMPLING_OFFSETS = {
    "disparity": lambda u, v, d0, d1: (-d0, np.zeros_like(d0)),
    "flow": lambda u, v, d0, d1: (u, v),
    "cross": lambda u, v, d0, d1: (u - d1, v),
}


@pytest.mark.parametrize("level", [2, 3, 4, 5, 6])
@pytest.mark.parametrize("mode", sorted(SAMPLING_OFFSETS))
def test_scene_flow_warp_samples_where_its_mode_says(mode, level):
    rng = np.random.default_rng(level)
    features = rng.random((BATCH, HEIGHT, WIDTH, 5), dtype=np.float32)
    # Level pixels on remap's grid; the estimate is in full-resolution pixels / 20.
    level_pixels = rng.integers(-6 * 32, 6 * 32, size=(BATCH, HEIGHT, WIDTH, 4)) * REMAP_STEP
    estimate = (level_pixels * 2.0**level / ESTIMATE_SCALE).astype(np.float32)
    inputs = [ops.convert_to_tensor(features), ops.convert_to_tensor(estimate)]
    warped = ops.convert_to_numpy(SceneFlowWarp(mode, level)(inputs))
    dx, dy = SAMPLING_OFFSETS[mode](*np.moveaxis(level_pixels, -1, 0))
    x, y = _grid(dx.shape)
    np.testing.assert_allclose(warped, _remap(features, x + dx, y + dy), atol=1e-5)


def test_scene_flow_warp_rejects_an_unknown_mode():
    with pytest.raises(ValueError, match="'sideways'"):
        SceneFlowWarp("sideways", 2)


def _weighted_sum(weights):
    """A scalar objective whose gradient is a generic combination of the outputs' gradients."""
    return lambda out: ops.sum(out * ops.convert_to_tensor(weights))


def test_gradient_with_respect_to_the_image_matches_finite_differences():
    rng = np.random.default_rng(3)
    image = rng.random((2, 3, 4, 2), dtype=np.float32)
    displacement = rng.uniform(-1.5, 1.5, size=(2, 2, 3, 4)).astype(np.float32)
    dx, dy = (ops.convert_to_tensor(d) for d in displacement)
    objective = _weighted_sum(rng.normal(size=image.shape).astype(np.float32))

    def fn(tensor):
        return objective(bilinear_warp(tensor, dx, dy))

    np.testing.assert_allclose(gradient(fn, image), central_differences(fn, image, 1e-2), atol=1e-4)


@pytest.mark.parametrize("axis", ["dx", "dy"])
def test_gradient_with_respect_to_the_displacement_matches_finite_differences(axis):
    rng = np.random.default_rng(4)
    image = ops.convert_to_tensor(rng.random((2, 4, 5, 2), dtype=np.float32))
    shape = (2, 4, 5)
    x, y = _grid(shape)
    # Targets strictly inside cells (bilinear sampling has kinks on the grid
    # lines), a few of them beyond the border where the gradient must vanish.
    target_x = rng.integers(0, shape[2] - 1, size=shape) + rng.uniform(0.2, 0.8, size=shape)
    target_y = rng.integers(0, shape[1] - 1, size=shape) + rng.uniform(0.2, 0.8, size=shape)
    target_x[0, 0, :] = -2.5
    target_y[1, :, 0] = shape[1] + 1.5
    dx, dy = (target_x - x).astype(np.float32), (target_y - y).astype(np.float32)
    objective = _weighted_sum(rng.normal(size=(*shape, 2)).astype(np.float32))

    if axis == "dx":
        point, fixed = dx, ops.convert_to_tensor(dy)

        def fn(tensor):
            return objective(bilinear_warp(image, tensor, fixed))
    else:
        point, fixed = dy, ops.convert_to_tensor(dx)

        def fn(tensor):
            return objective(bilinear_warp(image, fixed, tensor))

    expected = central_differences(fn, point, 1e-2)
    assert np.count_nonzero(expected) > point.size // 2
    np.testing.assert_allclose(gradient(fn, point), expected, atol=1e-4)


def test_config_round_trip_and_keras_file(tmp_path):
    rng = np.random.default_rng(5)
    features = rng.random((BATCH, HEIGHT, WIDTH, 3), dtype=np.float32)
    estimate = rng.normal(size=(BATCH, HEIGHT, WIDTH, 4)).astype(np.float32)
    assert_layer_round_trips(SceneFlowWarp("cross", 3, name="warp_cross"), [features, estimate], tmp_path)
