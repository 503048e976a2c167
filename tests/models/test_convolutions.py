"""Initialisation of the convolution blocks: the cost volumes are visible from the first step.

A defect found by the learning diagnosis: with the authors' gain-1 orthogonal
kernels and cost volumes divided by K again, a fresh network's costs were
1e-8 (level 6) to 2e-5 (level 2), 1,000 to 100,000 times smaller than the
features concatenated beside them, and training never learned to match.
"""

import keras
import numpy as np
import pytest

from pwoc3d_keras.constants import PYRAMID_LEVELS
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.synthetic import SyntheticScenes
from pwoc3d_keras.layers.preprocessing import resize_bilinear
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig
from pwoc3d_keras.models.convolutions import LEAKY_RELU_GAIN, BilinearUpsampling, conv, placeholder_kernels, upconv
from pwoc3d_keras.models.occlusion_estimator import VISIBLE_LOGIT
from small_networks import small_model

pytestmark = pytest.mark.multibackend


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))


@pytest.mark.large
@pytest.mark.parametrize("variant", ["basic", "fpn"])
def test_fresh_cost_volumes_are_on_the_scale_of_the_features(variant):
    model = PWOC3D(PWOC3DConfig(variant=variant))
    sample = SyntheticScenes(1, 128, 256, seed=3)[0]
    images = {key: sample[key][None] for key in IMAGE_KEYS}
    names = [
        name
        for level in PYRAMID_LEVELS
        for name in (f"cost_volume_right_t0_{level}", f"cost_volume_left_t1_{level}", f"cost_volume_right_t1_{level}")
    ]
    volumes = [model.get_layer(name) for name in names]
    probe = keras.Model(model.input, [v.output for v in volumes] + [v.input[0] for v in volumes])
    outputs = [keras.ops.convert_to_numpy(x) for x in probe(images)]
    for name, volume, features in zip(names, outputs[: len(names)], outputs[len(names):]):
        ratio = _rms(volume) / _rms(features)
        assert 0.05 < ratio < 20, f"{name}: cost volume rms / feature rms = {ratio:.2e}"


def _kernel_gram(layer):
    """K^T K of a conv's kernel flattened to (k * k * C_in, C_out): gain^2 times the identity for an orthogonal one."""
    kernel = keras.ops.convert_to_numpy(layer.kernel).astype(np.float64)
    flat = kernel.reshape(-1, kernel.shape[-1])
    return flat.T @ flat


def test_placeholder_kernels_are_zeros_inside_the_context_and_orthogonal_after_it():
    with placeholder_kernels():
        placeholder = conv(8, "placeholder", "float32")
        given = upconv(4, "upsample", "float32", activation=None, kernel_initializer=BilinearUpsampling())
        placeholder.build((1, 6, 6, 4))
        given.build((1, 6, 6, 4))
    drawn = conv(8, "drawn", "float32")
    drawn.build((1, 6, 6, 4))
    assert not np.any(keras.ops.convert_to_numpy(placeholder.kernel))
    # An initializer given by name is kept: only the default orthogonal draw is replaced.
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(given.kernel),
                                  keras.ops.convert_to_numpy(BilinearUpsampling()((4, 4, 4, 4))))
    np.testing.assert_allclose(_kernel_gram(drawn), LEAKY_RELU_GAIN**2 * np.eye(8), atol=1e-5)


def test_bilinear_upsampling_kernel_is_bilinear_interpolation():
    """Inside the border (where 'same' zero padding differs from clamping) it is `resize_bilinear`."""
    x = np.random.default_rng(0).normal(size=(2, 6, 8, 4)).astype(np.float32)
    layer = upconv(4, "upsample", "float32", activation=None, kernel_initializer=BilinearUpsampling())
    upsampled = keras.ops.convert_to_numpy(layer(x))
    expected = keras.ops.convert_to_numpy(resize_bilinear(x, (12, 16)))
    np.testing.assert_allclose(upsampled[:, 1:-1, 1:-1], expected[:, 1:-1, 1:-1], atol=1e-6)


def test_fresh_estimates_upsample_bilinearly():
    """Every level warps by the level above's estimate from the first step."""
    model = small_model("basic")
    kernel = keras.ops.convert_to_numpy(
        model.get_layer("scene_flow_estimator_4").get_layer("upsample_estimate").kernel
    )
    np.testing.assert_array_equal(kernel, keras.ops.convert_to_numpy(BilinearUpsampling()((4, 4, 4, 4))))


def test_bilinear_upsampling_names_a_wrong_shape():
    with pytest.raises(ValueError, match=r"\(4, 4, C, C\) kernel; got shape \(4, 4, 32, 4\)"):
        BilinearUpsampling()((4, 4, 32, 4))


def test_fresh_occlusion_masks_start_as_everything_visible():
    """Not random 0.3..0.7 per pixel, which would be multiplicative noise on every cost volume."""
    model = small_model("full")
    sample = SyntheticScenes(1, 64, 128, seed=4)[0]
    masks = keras.ops.convert_to_numpy(model({key: sample[key][None] for key in IMAGE_KEYS})["occlusion"])
    np.testing.assert_allclose(masks, 1.0 / (1.0 + np.exp(-VISIBLE_LOGIT)), rtol=1e-6)
    assert masks.shape == (1, 16, 32, 3)


def test_a_one_filter_convolution_trains_with_the_gradient_of_a_numpy_loop():
    """The occlusion mask's conv: PyTorch's CPU backward refused Keras' one-filter kernel."""
    rng = np.random.default_rng(5)
    x = rng.normal(size=(2, 5, 6, 16)).astype(np.float32)
    target = rng.normal(size=(2, 5, 6, 1)).astype(np.float32)
    layer = conv(1, "conv_mask", "float32", activation=None)
    model = keras.Sequential([keras.Input((5, 6, 16)), layer])
    kernel = keras.ops.convert_to_numpy(layer.kernel).astype(np.float64)
    padded = np.pad(x.astype(np.float64), ((0, 0), (1, 1), (1, 1), (0, 0)))
    output = np.zeros(target.shape)
    for dy in range(3):
        for dx in range(3):
            output += padded[:, dy:dy + 5, dx:dx + 6] @ kernel[dy, dx]
    # mean squared error: d loss / d output = 2 (output - target) / N
    residual = 2.0 * (output - target) / target.size
    gradient = np.zeros_like(kernel)
    for dy in range(3):
        for dx in range(3):
            gradient[dy, dx] = np.einsum("bhwc,bhwo->co", padded[:, dy:dy + 5, dx:dx + 6], residual)
    model.compile(optimizer=keras.optimizers.SGD(learning_rate=1.0), loss="mse")
    model.fit(x, target, batch_size=2, epochs=1, shuffle=False, verbose=0)
    np.testing.assert_allclose(keras.ops.convert_to_numpy(layer.kernel), kernel - gradient, atol=1e-5)
