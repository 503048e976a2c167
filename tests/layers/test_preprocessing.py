"""Tests of `pwoc3d_keras.layers.preprocessing`.

The resize reference is `tf.image.resize(method="bilinear", antialias=False)`,
the function the authors' TF2 code calls; TensorFlow is installed under every
Keras backend, so it stays an independent reference for JAX and PyTorch too.
"""

import keras
import numpy as np
import pytest
import tensorflow as tf
from keras import ops

from pwoc3d_keras.constants import MEAN_PIXELS
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.layers.preprocessing import (
    Postprocessing,
    Preprocessing,
    network_size,
    resize_bilinear,
)
from round_trip import assert_layer_round_trips

pytestmark = pytest.mark.multibackend

KITTI_SIZE, KITTI_NETWORK_SIZE = (375, 1242), (384, 1216)
# (input size, output size): KITTI's rounding to multiples of 64, integer
# downsampling, non-integer ratios both ways. Few shapes, as JAX compiles each.
RESIZES = [
    (KITTI_SIZE, KITTI_NETWORK_SIZE),
    ((48, 64), (12, 16)),
    ((5, 7), (12, 17)),
    ((13, 17), (6, 9)),
]
# An input size that is no multiple of 64, its network size and level-2 size.
IMAGE_SIZE, NETWORK_SIZE, LEVEL_2_SIZE = (70, 100), (64, 128), (16, 32)


def _tf_resize(images, size):
    return tf.image.resize(images, size, method="bilinear", antialias=False).numpy()


def _tensors(arrays):
    return [ops.convert_to_tensor(a) for a in arrays]


@pytest.mark.parametrize(("in_size", "out_size"), RESIZES)
def test_resize_bilinear_matches_tf_image_resize(in_size, out_size):
    images = np.random.default_rng(sum(in_size)).random((2, *in_size, 3), dtype=np.float32)
    resized = ops.convert_to_numpy(resize_bilinear(ops.convert_to_tensor(images), out_size))
    np.testing.assert_allclose(resized, _tf_resize(images, out_size), atol=1e-5)


@pytest.mark.parametrize(
    ("side", "expected"), [(96, 128), (160, 128), (375, 384), (1242, 1216), (64, 64)]
)
def test_network_size_rounds_half_to_even(side, expected):
    assert network_size(side, side) == (expected, expected)
    height, width = network_size(ops.convert_to_tensor(side), ops.convert_to_tensor(side))
    assert int(ops.convert_to_numpy(height)) == int(ops.convert_to_numpy(width)) == expected


def _images(seed):
    rng = np.random.default_rng(seed)
    return [rng.random((2, *IMAGE_SIZE, 3), dtype=np.float32) for _ in IMAGE_KEYS]


def test_preprocessing_resizes_to_multiples_of_64_and_subtracts_the_mean_pixel():
    images = _images(0)
    mean = MEAN_PIXELS["kitti"]
    outputs = Preprocessing(mean_pixel=mean)(_tensors(images))
    assert len(outputs) == len(IMAGE_KEYS)
    for image, output in zip(images, outputs):
        expected = _tf_resize(image, NETWORK_SIZE) - np.asarray(mean, dtype=np.float32)
        np.testing.assert_allclose(ops.convert_to_numpy(output), expected, atol=1e-5)


def _shape(shape):
    """A shape as the error messages print it, escaped for `pytest.raises(match=...)`."""
    return str(tuple(shape)).replace("(", r"\(").replace(")", r"\)")


@pytest.mark.parametrize("count", [3, 5])
def test_preprocessing_refuses_other_than_four_images(count):
    images = [np.zeros((1, 64, 64, 3), np.float32)] * count
    with pytest.raises(ValueError, match=rf"exactly four images .*got {count}"):
        Preprocessing()(_tensors(images))


def test_preprocessing_names_the_image_of_another_size():
    images = [np.zeros((1, 64, 64, 3), np.float32)] * 3 + [np.zeros((1, 64, 128, 3), np.float32)]
    with pytest.raises(ValueError, match=rf"same size.*right_t1: {_shape((1, 64, 128, 3))}"):
        Preprocessing()(_tensors(images))


def test_preprocessing_names_the_image_that_is_not_rgb():
    images = [np.zeros((1, 64, 64, 3), np.float32)] * 4
    images[1] = np.zeros((1, 64, 64, 4), np.float32)
    with pytest.raises(ValueError, match=rf"'right_t0' .*\(RGB\), got {_shape((1, 64, 64, 4))}"):
        Preprocessing()(_tensors(images))


@pytest.mark.parametrize(
    ("shape", "side"), [((1, 63, 64, 3), "height 63"), ((1, 64, 40, 3), "width 40")]
)
def test_preprocessing_names_the_image_below_64_px(shape, side):
    images = [np.zeros((1, 64, 64, 3), np.float32)] * 4
    images[2] = np.zeros(shape, np.float32)
    with pytest.raises(ValueError, match=rf"'left_t1' has {side}.*at least 64 px.*{_shape(shape)}"):
        Preprocessing()(_tensors(images))


def test_preprocessing_refuses_a_mean_pixel_without_three_values():
    with pytest.raises(ValueError, match=r"mean_pixel must have 3 values.*\(0\.5, 0\.5\)"):
        Preprocessing(mean_pixel=(0.5, 0.5))


def _postprocessing_inputs(estimate):
    return [estimate, np.zeros((2, *IMAGE_SIZE, 3), np.float32)]


def test_postprocessing_resizes_to_the_reference_and_multiplies_by_20():
    estimate = np.random.default_rng(1).normal(size=(2, *LEVEL_2_SIZE, 4)).astype(np.float32)
    output = ops.convert_to_numpy(Postprocessing()(_tensors(_postprocessing_inputs(estimate))))
    expected = _tf_resize(estimate, IMAGE_SIZE) * 20.0
    np.testing.assert_allclose(output, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("rescale", [False, True])
def test_postprocessing_rescales_for_the_rounding_to_64_on_request(rescale):
    # A constant field resizes to itself, leaving only the factors to see.
    estimate = np.broadcast_to(np.float32([1.0, 2.0, 3.0, 4.0]), (2, *LEVEL_2_SIZE, 4))
    layer = Postprocessing(rescale=rescale)
    output = ops.convert_to_numpy(layer(_tensors(_postprocessing_inputs(estimate))))
    sx, sy = (100 / 128, 70 / 64) if rescale else (1.0, 1.0)
    expected = 20.0 * np.array([1.0 * sx, 2.0 * sy, 3.0 * sx, 4.0 * sx])
    assert output.shape == (2, *IMAGE_SIZE, 4)
    np.testing.assert_allclose(output, np.broadcast_to(expected, output.shape), rtol=1e-6)


def test_preprocessing_config_round_trip_and_keras_file(tmp_path):
    images = _images(2)
    layer = Preprocessing(mean_pixel=MEAN_PIXELS["spring"], name="preprocessing")
    layer.build([image.shape for image in images])
    # A checkpoint sets the weight, not the config: the file must carry it.
    layer.mean_pixel.assign(np.float32(MEAN_PIXELS["kitti"]))
    assert_layer_round_trips(layer, images, tmp_path)


def test_postprocessing_config_round_trip_and_keras_file(tmp_path):
    estimate = np.random.default_rng(3).normal(size=(2, *LEVEL_2_SIZE, 4)).astype(np.float32)
    layer = Postprocessing(rescale=True, name="postprocessing")
    assert_layer_round_trips(layer, _postprocessing_inputs(estimate), tmp_path)
