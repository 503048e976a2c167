"""Loading the authors' checkpoints: every key mapped, bad checkpoints named."""

import os

import numpy as np
import pytest

import keras

from authors_checkpoint import write_checkpoint
from pwoc3d_keras.errors import CheckpointError
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, load_pwoc3d
from pwoc3d_keras.models.checkpoint import (
    MEAN_PIXEL_KEY,
    assign_checkpoint,
    checkpoint_tensors,
    checkpoint_variables,
    checkpoint_variant,
    read_checkpoint,
)
from recipe import VARIANTS, keys

pytestmark = [pytest.mark.multibackend, pytest.mark.large]


@pytest.fixture(scope="module")
def tensors(recipe_checkpoint):
    return read_checkpoint(recipe_checkpoint("occ"))


@pytest.fixture(scope="module")
def full_model():
    return PWOC3D(PWOC3DConfig(variant="full"))


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_checkpoint_key_maps_to_one_model_variable(variant, recipe_checkpoint):
    # keys.json lists the keys and shapes the authors' code writes.
    listed = {**keys(variant), MEAN_PIXEL_KEY: (3,)}
    variables = checkpoint_variables(PWOC3D(PWOC3DConfig(variant=VARIANTS[variant])))
    assert set(variables) == set(listed) == set(read_checkpoint(recipe_checkpoint(variant)))
    assert len({id(v) for v in variables.values()}) == len(variables)
    for key, shape in listed.items():
        assert tuple(variables[key].shape) == shape, key


FIRST_KERNEL = "sceneflow_estimators/{}/layer_with_weights-0/kernel/.ATTRIBUTES/VARIABLE_VALUE"


def _assert_model_holds(model, tensors):
    """Every variable is the checkpoint's array; the estimators' first kernels
    hold theirs in our cost-volume scale, and convert back to float32 round-off."""
    first_kernels = {FIRST_KERNEL.format(index) for index in range(5)}
    for key, variable in checkpoint_variables(model).items():
        if key not in first_kernels:
            np.testing.assert_array_equal(keras.ops.convert_to_numpy(variable), tensors[key], err_msg=key)
    stored = checkpoint_tensors(model)
    for key in first_kernels:
        np.testing.assert_allclose(stored[key], tensors[key], rtol=1e-6, atol=0, err_msg=key)


def test_loaded_weights_equal_the_checkpoint(tensors, full_model):
    assign_checkpoint(full_model, tensors)
    _assert_model_holds(full_model, tensors)


@pytest.mark.parametrize("index, channels", [(0, 196), (4, 32)])
def test_cost_volume_rows_are_stored_in_our_scale(tensors, full_model, index, channels):
    """Ours is the authors' cost volume times K sqrt(C): its kernel rows are theirs / (K sqrt(C))."""
    assign_checkpoint(full_model, tensors)
    level = 6 - index
    ours = keras.ops.convert_to_numpy(
        full_model.get_layer(f"scene_flow_estimator_{level}").get_layer("conv1").kernel
    )
    theirs = tensors[FIRST_KERNEL.format(index)]
    root = np.sqrt(channels)
    np.testing.assert_allclose(ours[:, :, :9], theirs[:, :, :9] / (9 * root), rtol=1e-6)
    np.testing.assert_allclose(ours[:, :, 9:171], theirs[:, :, 9:171] / (81 * root), rtol=1e-6)
    np.testing.assert_array_equal(ours[:, :, 171:], theirs[:, :, 171:])


def test_checkpoint_paths_prefix_index_or_folder(recipe_checkpoint):
    prefix = recipe_checkpoint("occ")
    for path in (prefix, prefix + ".index", os.path.dirname(prefix)):
        assert len(read_checkpoint(path)) == 209


def test_no_occlusion_checkpoint_loads_as_fpn(recipe_checkpoint):
    prefix = recipe_checkpoint("noocc")
    without = read_checkpoint(prefix)
    assert len(without) == 133 and checkpoint_variant(without) == "fpn"
    model = load_pwoc3d(prefix)
    assert model.pwoc3d_config.variant == "fpn"
    _assert_model_holds(model, without)


def test_missing_key_is_named_and_nothing_is_assigned(tensors, full_model):
    before = [keras.ops.convert_to_numpy(w) for w in full_model.weights]
    key = "context_network/layer_with_weights-3/kernel/.ATTRIBUTES/VARIABLE_VALUE"
    broken = {k: v + 1 for k, v in tensors.items() if k != key}
    with pytest.raises(CheckpointError, match="missing keys: " + key):
        assign_checkpoint(full_model, broken)
    for old, new in zip(before, full_model.weights):
        np.testing.assert_array_equal(old, keras.ops.convert_to_numpy(new))


def test_unexpected_and_mis_shaped_keys_are_named(tensors):
    model = PWOC3D(PWOC3DConfig(variant="fpn"))
    with pytest.raises(CheckpointError, match="unexpected keys: occlusion_estimators/0/"):
        assign_checkpoint(model, tensors)
    key = "sceneflow_estimators/2/layer_with_weights-0/kernel/.ATTRIBUTES/VARIABLE_VALUE"
    reshaped = {k: v for k, v in tensors.items() if not k.startswith("occlusion_estimators/")}
    reshaped[key] = reshaped[key][:, :, :100]
    with pytest.raises(CheckpointError, match=r"mis-shaped keys: " + key + r": checkpoint \(3, 3, 100, 128\), model \(3, 3, 275, 128\)"):
        assign_checkpoint(model, reshaped)


def test_checkpoint_of_another_network_is_refused(tmp_path):
    prefix = write_checkpoint(
        str(tmp_path / "resnet"),
        {"conv1/kernel/.ATTRIBUTES/VARIABLE_VALUE": np.zeros((7, 7, 3, 64), np.float32)},
    )
    with pytest.raises(CheckpointError, match="unexpected keys: conv1/kernel"):
        load_pwoc3d(prefix)


def test_the_refusal_of_a_foreign_checkpoint_is_a_summary(tmp_path):
    """It used to list all 133 missing keys in one 13 KB line."""
    arrays = {f"resnet/block{i}/kernel/.ATTRIBUTES/VARIABLE_VALUE": np.zeros((1, 1), np.float32) for i in range(40)}
    with pytest.raises(CheckpointError) as error:
        load_pwoc3d(write_checkpoint(str(tmp_path / "resnet"), arrays))
    message = str(error.value)
    assert "(133 missing, 40 unexpected, 0 mis-shaped)" in message
    assert message.count("and 130 more") == 1 and message.count("and 37 more") == 1
    assert message.endswith("the checkpoint holds 40 arrays, under resnet/ (40)")
    assert len(message) < 1000


def test_missing_and_unreadable_checkpoints(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope"):
        load_pwoc3d(tmp_path / "nope")
    (tmp_path / "junk.index").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk"):
        load_pwoc3d(tmp_path / "junk")
    with pytest.raises(CheckpointError, match="no TensorFlow checkpoint found in folder"):
        read_checkpoint(tmp_path)


def test_weights_file_variant_is_recognised(tmp_path):
    model = PWOC3D(PWOC3DConfig(variant="fpn"))
    model.save_weights(tmp_path / "fpn.weights.h5")
    loaded = load_pwoc3d(tmp_path / "fpn.weights.h5")
    assert loaded.pwoc3d_config.variant == "fpn"
    for a, b in zip(model.weights, loaded.weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(a), keras.ops.convert_to_numpy(b))


def test_a_narrow_model_refuses_the_authors_checkpoint_naming_the_width(recipe_checkpoint):
    with pytest.raises(CheckpointError, match=r"full-width network; this model has PWOC3DConfig.width=0.25"):
        load_pwoc3d(recipe_checkpoint("occ"), PWOC3DConfig(width=0.25))
