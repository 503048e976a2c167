"""Tests of `pwoc3d_keras.layers.occlusion` against NumPy broadcasting."""

import keras
import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.layers.occlusion import OcclusionMask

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
    layer = OcclusionMask(name="mask_flow")
    inputs = [ops.convert_to_tensor(warped), ops.convert_to_tensor(mask)]
    expected = ops.convert_to_numpy(layer(inputs))

    clone = OcclusionMask.from_config(layer.get_config())
    assert clone.get_config() == layer.get_config()
    np.testing.assert_array_equal(ops.convert_to_numpy(clone(inputs)), expected)

    assert keras.saving.get_registered_name(OcclusionMask) == "pwoc3d>OcclusionMask"
    symbolic = [keras.Input(shape=warped.shape[1:]), keras.Input(shape=mask.shape[1:])]
    keras.Model(symbolic, layer(symbolic)).save(tmp_path / "occlusion.keras")
    loaded = keras.saving.load_model(tmp_path / "occlusion.keras")
    np.testing.assert_array_equal(ops.convert_to_numpy(loaded(inputs)), expected)
