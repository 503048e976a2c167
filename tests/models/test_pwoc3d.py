"""The PWOC-3D model's contract (parity with the authors' outputs is in test_parity.py)."""

import dataclasses

import numpy as np
import pytest

import keras

from pwoc3d_keras.contract import IMAGE_KEYS, MULTISCALE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, PWOC3DLayer
from small_networks import small_config, small_model

pytestmark = pytest.mark.multibackend


@pytest.fixture(scope="module")
def official(recipe_model):
    """A full model loaded from an authors'-format checkpoint (the recipe's)."""
    return recipe_model("occ")


@pytest.fixture(scope="module")
def small():
    """A small full model (tests/small_networks.py) with its random initial weights."""
    return small_model("full")


def assert_same_model(a, b, images):
    """Identical weights, and outputs equal up to the run-to-run float round-off
    of multi-threaded reductions, which the recipe checkpoint's pixel-sized warps
    amplify (1.1e-6 of the max seen; the weights are the exact check)."""
    for wa, wb in zip(a.weights, b.weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(wa), keras.ops.convert_to_numpy(wb))
    # Direct calls: `predict` would compile each model first, for one batch.
    before, after = _numpy(a(images)), _numpy(b(images))
    assert set(before) == set(after)
    for key in before:
        np.testing.assert_allclose(after[key], before[key], rtol=0, atol=1e-5 * np.abs(before[key]).max(), err_msg=key)


def _numpy(outputs):
    return {key: keras.ops.convert_to_numpy(value) for key, value in outputs.items()}


def random_images(batch=1, height=64, width=128, seed=0):
    rng = np.random.default_rng(seed)
    return {key: rng.random((batch, height, width, 3), dtype=np.float32) for key in IMAGE_KEYS}


@pytest.mark.large
def test_mean_pixel_comes_from_the_checkpoint(official):
    mean_pixel = keras.ops.convert_to_numpy(official.get_layer("preprocessing").mean_pixel)
    np.testing.assert_allclose(mean_pixel, [0.3791041, 0.39846687, 0.38367166], rtol=1e-6)


@pytest.mark.large
@pytest.mark.parametrize(
    "variant, count", [("full", 8_046_625), ("fpn", 5_900_404), ("basic", 4_855_584)]
)
def test_trainable_parameters(variant, count):
    model = PWOC3D(PWOC3DConfig(variant=variant))
    assert sum(int(np.prod(w.shape)) for w in model.trainable_weights) == count


@pytest.mark.large_under("jax")
def test_outputs_and_their_shapes():
    outputs = small_model()(random_images(batch=2, height=70, width=130))
    assert tuple(outputs[PRED_SCENE_FLOW].shape) == (2, 70, 130, 4)
    # 70 x 130 runs at 64 x 128 (the size of most tests here, whose operations
    # JAX has then compiled already): level l is 64 / 2**l by 128 / 2**l.
    for level, key in zip((6, 5, 4, 3, 2), MULTISCALE_KEYS):
        assert tuple(outputs[key].shape) == (2, 64 // 2**level, 128 // 2**level, 4)
    masks = keras.ops.convert_to_numpy(outputs[PRED_OCCLUSION])
    assert masks.shape == (2, 16, 32, 3)
    assert masks.min() >= 0.0 and masks.max() <= 1.0


def test_variants_without_occlusion_have_no_masks():
    for variant in ("fpn", "basic"):
        assert PRED_OCCLUSION not in small_model(variant).output_names


def test_one_feature_tower_serves_all_four_images(small):
    model = small
    tower = model.get_layer("feature_pyramid_network")
    assert len(tower._inbound_nodes) == 4
    towers = [layer for layer in model.layers if layer.name.startswith("feature_pyramid")]
    assert towers == [tower]


def test_every_weight_has_a_path_of_its_own(small, tmp_path):
    """PyTorch registers a model's parameters by weight path: a repeated path
    leaves weights unregistered, and `zero_grad` then lets their gradients add
    up from step to step (float16 loss scaling never recovers from one overflow)."""
    small.save(tmp_path / "pwoc3d.keras")
    inputs = {key: keras.Input((None, None, 3), name=key) for key in IMAGE_KEYS}
    user = keras.Model(inputs, PWOC3DLayer(small_config("fpn"))(inputs))
    for model in (small, keras.saving.load_model(tmp_path / "pwoc3d.keras"), user):
        paths = [weight.path for weight in model.weights]
        assert len(set(paths)) == len(paths), sorted(p for p in paths if paths.count(p) > 1)[:4]
        if keras.backend.backend() == "torch":
            registered = {id(parameter) for parameter in model.parameters()}
            assert registered == {id(weight.value) for weight in model.weights}


def test_a_list_in_image_key_order_equals_the_dict(small):
    images = random_images()
    as_dict = small(images)[PRED_SCENE_FLOW]
    as_list = small([images[key] for key in IMAGE_KEYS])[PRED_SCENE_FLOW]
    np.testing.assert_array_equal(keras.ops.convert_to_numpy(as_dict), keras.ops.convert_to_numpy(as_list))


def test_rescaled_output_multiplies_by_the_resize_ratio(small):
    images = random_images(height=70, width=130)
    rescaled = PWOC3D(dataclasses.replace(small.pwoc3d_config, rescale_output=True))
    rescaled.set_weights(small.get_weights())
    a = _numpy(small(images))[PRED_SCENE_FLOW]
    b = _numpy(rescaled(images))[PRED_SCENE_FLOW]
    # 70 x 130 runs at 64 x 128.
    np.testing.assert_allclose(b, a * np.array([130 / 128, 70 / 64, 130 / 128, 130 / 128]), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(
    "images, message",
    [
        (lambda x: [x[k] for k in IMAGE_KEYS[:3]], "exactly four images"),
        (lambda x: [x[k] for k in IMAGE_KEYS] + [x["left_t0"]], "exactly four images"),
        (lambda x: {k: x[k] for k in IMAGE_KEYS[:3]}, "exactly the four images"),
        (lambda x: {**x, "right_t1": x["right_t1"][:, :, :96]}, "same size"),
        (lambda x: {**x, "left_t1": x["left_t1"][..., :1]}, "'left_t1' must have shape"),
        (lambda x: {k: v[:, :, :60] for k, v in x.items()}, "width 60"),
        (lambda x: {k: v[:, :40] for k, v in x.items()}, "height 40"),
    ],
)
def test_bad_input_gets_a_clear_error(images, message):
    with pytest.raises(ValueError, match=message):
        small_model("basic")(images(random_images()))


def test_config_round_trip():
    config = PWOC3DConfig(variant="fpn", search_range=3, mean_pixel=(0.1, 0.2, 0.3), rescale_output=True,
                          dtype_policy="mixed_bfloat16", width=0.25)
    assert PWOC3DConfig.from_dict(config.to_dict()) == config
    model = PWOC3D(config)
    assert PWOC3D.from_config(model.get_config()).pwoc3d_config == config
    with pytest.raises(ValueError, match="variant"):
        PWOC3DConfig(variant="pwc")


def test_keras_file_round_trip(small, tmp_path):
    path = tmp_path / "pwoc3d.keras"
    small.save(path)
    loaded = keras.saving.load_model(path)
    assert isinstance(loaded, PWOC3D)
    assert loaded.pwoc3d_config == small.pwoc3d_config
    assert_same_model(small, loaded, random_images(seed=1))


def test_layer_inside_a_user_model_round_trips(tmp_path):
    inputs = {key: keras.Input((None, None, 3), name=key) for key in IMAGE_KEYS}
    scene_flow = PWOC3DLayer(small_config("fpn"))(inputs)
    head = keras.layers.Conv2D(2, 3, padding="same", name="head")(scene_flow)
    user = keras.Model(inputs, {"scene_flow": scene_flow, "head": head})
    user.save(tmp_path / "user.keras")
    assert_same_model(user, keras.saving.load_model(tmp_path / "user.keras"), random_images(batch=2, seed=2))


def test_layer_returns_all_outputs_on_request():
    layer = PWOC3DLayer(small_config(), return_all=True)
    outputs = layer(random_images())
    assert set(outputs) == {PRED_SCENE_FLOW, PRED_OCCLUSION, *MULTISCALE_KEYS}
    assert PWOC3DLayer.from_config(layer.get_config()).return_all


@pytest.mark.large_under("jax")
def test_width_scales_the_hidden_channels_and_keeps_the_outputs(small):
    full_width = PWOC3D(PWOC3DConfig())
    assert small.count_params() < full_width.count_params() / 10
    tower = small.get_layer("feature_pyramid_network")
    assert [output.shape[-1] for output in tower.outputs] == [49, 32, 24, 16, 8]
    outputs = small(random_images())
    assert outputs[PRED_SCENE_FLOW].shape[-1] == 4 and outputs[PRED_OCCLUSION].shape[-1] == 3


@pytest.mark.parametrize("width", [0.0, 0.1, float("nan"), float("inf")])
def test_a_width_without_two_channels_in_every_layer_is_refused(width):
    with pytest.raises(ValueError, match="width must be a finite number >= 0.125"):
        PWOC3DConfig(width=width)
