"""Loading the authors' checkpoints: every key mapped, bad checkpoints named."""

import numpy as np
import pytest

import keras

from authors_checkpoint import write_checkpoint
from pwoc3d_keras.errors import CheckpointError
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, load_pwoc3d
from pwoc3d_keras.models.checkpoint import (
    assign_checkpoint,
    checkpoint_variables,
    checkpoint_variant,
    read_checkpoint,
)
from reference import checkpoint_prefix

pytestmark = pytest.mark.multibackend


@pytest.fixture(scope="module")
def tensors(fixtures_dir):
    return read_checkpoint(checkpoint_prefix(fixtures_dir))


@pytest.fixture(scope="module")
def full_model():
    return PWOC3D(PWOC3DConfig(variant="full"))


def test_every_checkpoint_key_maps_to_one_model_variable(tensors, full_model, fixtures_dir):
    import json

    listed = json.loads((fixtures_dir / "official" / "official_checkpoint_variables.json").read_text())
    listed.pop("_CHECKPOINTABLE_OBJECT_GRAPH")
    variables = checkpoint_variables(full_model)
    assert set(variables) == set(listed) == set(tensors)
    assert len({id(v) for v in variables.values()}) == len(variables)
    for key, shape in listed.items():
        assert tuple(variables[key].shape) == tuple(shape), key


def test_loaded_weights_equal_the_checkpoint(tensors, full_model):
    assign_checkpoint(full_model, tensors)
    for key, variable in checkpoint_variables(full_model).items():
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(variable), tensors[key], err_msg=key)


def test_checkpoint_paths_prefix_index_or_folder(fixtures_dir):
    prefix = checkpoint_prefix(fixtures_dir)
    for path in (prefix, prefix + ".index", str(fixtures_dir / "official" / "checkpoint")):
        assert len(read_checkpoint(path)) == 209


def test_no_occlusion_checkpoint_loads_as_fpn(tensors, tmp_path):
    without = {k: v for k, v in tensors.items() if not k.startswith("occlusion_estimators/")}
    prefix = write_checkpoint(str(tmp_path / "pwoc3d-noocc"), without)
    assert checkpoint_variant(read_checkpoint(prefix)) == "fpn"
    model = load_pwoc3d(prefix)
    assert model.pwoc3d_config.variant == "fpn"
    for key, variable in checkpoint_variables(model).items():
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(variable), without[key], err_msg=key)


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
