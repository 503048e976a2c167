"""Tests of `pwoc3d_keras.layers.occlusion_mask` against NumPy broadcasting."""

import keras
import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.layers.occlusion_mask import OcclusionMask
from round_trip import assert_layer_round_trips

pytestmark = pytest.mark.multibackend


def _inputs(seed):
    rng = np.random.default_rng(seed)
    warped = rng.normal(size=(2, 5, 7, 6)).astype(np.float32)
    mask = rng.random((2, 5, 7, 1), dtype=np.float32)
    return warped, mask


def _masked(warped, mask):
    inputs = [ops.convert_to_tensor(warped), ops.convert_to_tensor(mask)]
    return ops.convert_to_numpy(OcclusionMask()(inputs))


def test_scales_every_channel_by_the_pixel_mask():
    warped, mask = _inputs(0)
    expected = np.stack([warped[..., c] * mask[..., 0] for c in range(warped.shape[-1])], axis=-1)
    np.testing.assert_allclose(_masked(warped, mask), expected, rtol=1e-6)


def test_occluded_pixels_vanish_and_visible_ones_pass_unchanged():
    warped, _ = _inputs(1)
    mask = np.ones(warped.shape[:3] + (1,), dtype=np.float32)
    mask[:, 2:4, 1:5] = 0.0
    masked = _masked(warped, mask)
    assert np.all(masked[:, 2:4, 1:5] == 0.0)
    np.testing.assert_array_equal(masked[:, :2], warped[:, :2])
    np.testing.assert_array_equal(masked[:, 4:], warped[:, 4:])


def test_config_round_trip_and_keras_file(tmp_path):
    warped, mask = _inputs(2)
    assert_layer_round_trips(OcclusionMask(name="mask_flow"), [warped, mask], tmp_path)
