"""Dtype policies: where each one reaches, what stays float32, and what a half type costs in pixels."""

import keras
import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.layers import CostVolume, OcclusionMask, Postprocessing, Preprocessing, SceneFlowWarp
from pwoc3d_keras.models import PWOC3DConfig, PWOC3DLayer, load_pwoc3d
from pwoc3d_keras.models.precision import SLOW_BFLOAT16_RATIO, cpu_flags, slow_bfloat16_reason
from pwoc3d_keras.training.pipeline import make_dataset
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.sources import dataset_split
from pwoc3d_keras.training.trainer import compile_for_recipe
from recipe import SCENES
from small_networks import FEW_STEPS_EAGERLY, small_config, small_model

pytestmark = pytest.mark.multibackend

MIXED = {"mixed_bfloat16": "bfloat16", "mixed_float16": "float16"}
ISLANDS = (SceneFlowWarp, CostVolume, OcclusionMask, Preprocessing, Postprocessing)
# Max |scene flow - float32's| in pixels on the recipe scenes (outputs up to 15 px).
# Measured on TensorFlow, JAX and PyTorch (2-core AMD EPYC): bfloat16 0.083 ... 0.157 px,
# float16 0.012 ... 0.018 px; the bounds leave 2x margin.
BOUND_PX = {"mixed_bfloat16": 0.3, "mixed_float16": 0.04}


@pytest.fixture
def global_policy():
    """Set Keras' global dtype policy for one test, restored after it."""
    before = keras.config.dtype_policy()
    yield keras.config.set_dtype_policy
    keras.config.set_dtype_policy(before)


def all_layers(model):
    """Every layer of `model`, inside its sub-networks too."""
    for layer in model.layers:
        yield layer
        if isinstance(layer, keras.Model):
            yield from all_layers(layer)


def convolutions(model):
    return [layer for layer in all_layers(model) if isinstance(layer, (keras.layers.Conv2D, keras.layers.Conv2DTranspose))]


def random_images(height=64, width=128, seed=0):
    rng = np.random.default_rng(seed)
    return {key: rng.random((1, height, width, 3), dtype=np.float32) for key in IMAGE_KEYS}


@pytest.mark.parametrize("policy", sorted(MIXED))
def test_the_policy_reaches_every_convolution(policy):
    model = small_model("full", dtype_policy=policy)
    layers = convolutions(model)
    # 21 in the pyramid, 38 in the scene flow and 38 in the occlusion estimators, 7 in the context network.
    assert len(layers) == 104
    assert {(layer.dtype_policy.name, layer.compute_dtype) for layer in layers} == {(policy, MIXED[policy])}
    assert {layer.dtype_policy.name for layer in model.layers if isinstance(layer, keras.Model)} == {policy}
    assert model.dtype_policy.name == policy
    assert {keras.backend.standardize_dtype(w.dtype) for w in model.weights} == {"float32"}


@pytest.mark.parametrize("policy", sorted(MIXED))
@pytest.mark.large_under("jax")
def test_warps_cost_volumes_resizes_and_outputs_stay_float32(policy):
    model = small_model("full", dtype_policy=policy)
    islands = [layer for layer in all_layers(model) if isinstance(layer, ISLANDS)]
    # 12 warps, 15 cost volumes, 15 masks, pre- and postprocessing.
    assert len(islands) == 12 + 15 + 15 + 2
    assert {layer.compute_dtype for layer in islands} == {"float32"}
    # What they compute at run time, not only what they declare.
    names = ["warp_left_t1_2", "mask_right_t1_2", "cost_volume_right_t0_2", "postprocessing"]
    probe = keras.Model(model.input, [model.get_layer(name).output for name in names])
    computed = probe(random_images())
    assert [keras.backend.standardize_dtype(x.dtype) for x in computed] == ["float32"] * len(names)
    estimator_input = keras.Model(model.input, model.get_layer("estimator_input_2").output)(random_images())
    assert keras.backend.standardize_dtype(estimator_input.dtype) == MIXED[policy]
    outputs = model(random_images())
    assert {key: keras.backend.standardize_dtype(x.dtype) for key, x in outputs.items()} == {
        key: "float32" for key in outputs}


def test_the_global_policy_applies_when_the_config_names_none(global_policy):
    global_policy("mixed_bfloat16")
    model = small_model("basic")
    assert model.pwoc3d_config.dtype_policy == "mixed_bfloat16"
    assert {layer.compute_dtype for layer in convolutions(model)} == {"bfloat16"}
    assert {layer.compute_dtype for layer in all_layers(model) if isinstance(layer, ISLANDS)} == {"float32"}
    assert small_model("basic", dtype_policy="float32").get_layer("context_network").get_layer(
        "conv1").compute_dtype == "float32"


def test_policies_pwoc3d_does_not_run_under_are_refused(global_policy):
    with pytest.raises(ValueError, match="dtype_policy must be one of .* got 'bfloat16'"):
        PWOC3DConfig(dtype_policy="bfloat16")
    global_policy("float16")
    with pytest.raises(ValueError, match="global Keras dtype policy is 'float16'"):
        small_model("basic")


def test_keras_files_keep_the_policy(tmp_path, global_policy):
    model = small_model("basic", dtype_policy="mixed_bfloat16")
    model.save(tmp_path / "model.keras")
    images = {key: keras.Input((None, None, 3), name=key) for key in IMAGE_KEYS}
    user = keras.Model(images, PWOC3DLayer(small_config("basic"), dtype="mixed_float16")(images))
    user.save(tmp_path / "user.keras")
    global_policy("float32")
    loaded = keras.saving.load_model(tmp_path / "model.keras")
    assert loaded.pwoc3d_config.dtype_policy == "mixed_bfloat16"
    assert {layer.compute_dtype for layer in convolutions(loaded)} == {"bfloat16"}
    layer = keras.saving.load_model(tmp_path / "user.keras").layers[-1]
    assert isinstance(layer, PWOC3DLayer)
    assert layer.pwoc3d_config.dtype_policy == "mixed_float16"
    assert {conv.compute_dtype for conv in convolutions(layer.network)} == {"float16"}


def test_the_layer_refuses_two_different_policies():
    with pytest.raises(ValueError, match="dtype='mixed_float16' and config.dtype_policy='mixed_bfloat16'"):
        PWOC3DLayer(PWOC3DConfig(variant="basic", dtype_policy="mixed_bfloat16"), dtype="mixed_float16")


def test_one_weights_file_loads_into_every_policy(tmp_path):
    saved = small_model("basic", dtype_policy="mixed_float16")
    saved.save_weights(tmp_path / "basic.weights.h5")
    expected = [keras.ops.convert_to_numpy(w) for w in saved.weights]
    for policy in ("float32", *MIXED):
        loaded = load_pwoc3d(tmp_path / "basic.weights.h5", dtype_policy=policy)
        assert loaded.pwoc3d_config.dtype_policy == policy
        for weight, value in zip(loaded.weights, expected):
            np.testing.assert_array_equal(keras.ops.convert_to_numpy(weight), value)


@pytest.fixture(scope="module")
def float32_predictions(recipe_model, recipe_scenes):
    model = recipe_model("occ")
    return {scene: model.predict(recipe_scenes[scene], verbose=0) for scene in SCENES}


@pytest.mark.large
@pytest.mark.parametrize("policy", sorted(MIXED))
def test_half_precision_stays_within_its_bound_of_float32(policy, recipe_checkpoint, recipe_scenes,
                                                          float32_predictions):
    model = load_pwoc3d(recipe_checkpoint("occ"), dtype_policy=policy)
    # One scene in float16: TensorFlow's CPU float16 convolutions are slow.
    for scene in SCENES if policy == "mixed_bfloat16" else SCENES[:1]:
        outputs = model.predict(recipe_scenes[scene], verbose=0)
        difference = np.abs(outputs[PRED_SCENE_FLOW] - float32_predictions[scene][PRED_SCENE_FLOW]).max()
        # Above float32's run-to-run noise (1e-5 of the outputs' 13 px): the half type is in use.
        assert 1e-3 < difference <= BOUND_PX[policy], (scene, difference)
        masks = np.abs(outputs[PRED_OCCLUSION] - float32_predictions[scene][PRED_OCCLUSION]).max()
        assert masks <= 0.05, (scene, masks)


@pytest.mark.parametrize("policy", sorted(MIXED))
@pytest.mark.large_under("jax")
def test_fit_lowers_the_loss(policy):
    """Ten steps on one fixed 64x64 batch at a high rate overfit it; float16 gets loss scaling."""
    keras.utils.set_random_seed(0)
    recipe = get_recipe("synthetic", learning_rates=(1e-3,), boundary_epochs=(), schedule="piecewise")
    model = small_model("basic", dtype_policy=policy)
    source = dataset_split("synthetic", "train", synthetic_shape=(1, 64, 64))
    inputs, targets = next(iter(make_dataset(source, output_keys=list(model.output))))
    # The policy's casts and loss scaling are the same in eager and compiled steps.
    compile_for_recipe(model, recipe, steps_per_epoch=1, run_eagerly=FEW_STEPS_EAGERLY)
    scaled = isinstance(model.optimizer, keras.optimizers.LossScaleOptimizer)
    assert scaled == (policy == "mixed_float16")
    inputs = {k: v.numpy() for k, v in inputs.items()}
    targets = {k: v.numpy() for k, v in targets.items()}
    losses = model.fit(inputs, targets, epochs=10, verbose=0).history["loss"]
    assert np.all(np.isfinite(losses))
    assert losses[-1] < 0.8 * losses[0], losses
    assert {keras.backend.standardize_dtype(w.dtype) for w in model.weights} == {"float32"}


X86_CPUINFO = "processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Processor\nflags\t\t: fpu avx2 avx512f avx512_vnni\n\n"
ARM_CPUINFO = "processor\t: 0\nFeatures\t: fp asimd bf16 i8mm\nCPU implementer\t: 0x41\n"


@pytest.mark.parametrize("text, flags", [
    (X86_CPUINFO, {"fpu", "avx2", "avx512f", "avx512_vnni"}),
    (ARM_CPUINFO, {"fp", "asimd", "bf16", "i8mm"}),
    ("processor\t: 0\n", None),
])
def test_cpu_flags_are_read_from_cpuinfo_on_x86_and_arm(tmp_path, text, flags):
    (tmp_path / "cpuinfo").write_text(text)
    assert cpu_flags(tmp_path / "cpuinfo") == flags
    assert cpu_flags(tmp_path / "missing") is None


@pytest.mark.parametrize("devices, text, slow", [
    (["cpu:0"], X86_CPUINFO, True),                                      # Ice Lake, Cascade Lake
    (["cpu:0"], X86_CPUINFO.replace("avx512f", "avx512f avx512_bf16"), False),  # Cooper Lake, Zen 4
    (["cpu:0"], X86_CPUINFO.replace("avx512f", "avx512f amx_bf16"), False),     # Sapphire Rapids
    (["cpu:0"], ARM_CPUINFO, False),                                     # Arm with BF16
    (["gpu:0"], X86_CPUINFO, False),                                     # the network runs on the GPU
    (["cpu:0"], "processor\t: 0\n", False),                             # flags unknown: not judged
])
def test_bfloat16_is_called_slow_only_on_a_cpu_without_bfloat16_instructions(tmp_path, devices, text, slow):
    (tmp_path / "cpuinfo").write_text(text)
    reason = slow_bfloat16_reason(devices, tmp_path / "cpuinfo")
    if not slow:
        assert reason is None
    else:
        assert "no bfloat16 instructions" in reason and f"{SLOW_BFLOAT16_RATIO:g}x slower than float32" in reason
