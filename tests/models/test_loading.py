"""`load_pwoc3d` of Keras weights files: the variant and width are read off the file, one network is built."""

import h5py
import numpy as np
import pytest

import keras

from pwoc3d_keras.errors import CheckpointError, FormatError
from pwoc3d_keras.models import PWOC3DConfig, load_pwoc3d, loading
from small_networks import SMALL_WIDTH, small_model

@pytest.fixture
def built(monkeypatch):
    """The configs of every PWOC3D the loader builds, in order."""
    configs = []
    real = loading.PWOC3D

    def counting(config, **kwargs):
        configs.append(config)
        return real(config, **kwargs)

    monkeypatch.setattr(loading, "PWOC3D", counting)
    return configs


# The variant and width are read off the file's shapes, the same on every
# backend: one of the cases is loaded under each, all of them under TensorFlow.
@pytest.mark.parametrize("variant, width", [
    pytest.param("full", SMALL_WIDTH, marks=pytest.mark.multibackend),
    *((variant, width) for variant in ("basic", "fpn", "full") for width in (SMALL_WIDTH, 0.5)
      if (variant, width) != ("full", SMALL_WIDTH)),
])
def test_the_file_gives_variant_and_width_and_one_network_is_built(tmp_path, built, variant, width):
    saved = small_model(variant, width=width)
    saved.save_weights(tmp_path / "model.weights.h5")
    loaded = load_pwoc3d(tmp_path / "model.weights.h5", dtype_policy="mixed_bfloat16")
    assert [(c.variant, c.width, c.dtype_policy) for c in built] == [(variant, width, "mixed_bfloat16")]
    assert loaded.pwoc3d_config.dtype_policy == "mixed_bfloat16"
    for a, b in zip(saved.weights, loaded.weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(a), keras.ops.convert_to_numpy(b))


@pytest.mark.multibackend
def test_a_given_config_is_built_once_under_the_given_policy(tmp_path, built):
    small_model("fpn").save_weights(tmp_path / "fpn.weights.h5")
    config = PWOC3DConfig(variant="fpn", width=SMALL_WIDTH, rescale_output=True)
    loaded = load_pwoc3d(tmp_path / "fpn.weights.h5", config, dtype_policy="mixed_float16")
    assert len(built) == 1
    assert loaded.pwoc3d_config.rescale_output and loaded.pwoc3d_config.dtype_policy == "mixed_float16"


@pytest.mark.multibackend
def test_weights_of_another_network_are_refused_naming_the_file(tmp_path):
    inputs = keras.Input((8,))
    keras.Model(inputs, keras.layers.Dense(2)(inputs)).save_weights(tmp_path / "dense.weights.h5")
    with pytest.raises(CheckpointError, match="dense.weights.h5 holds 2 arrays .* matches no PWOC-3D network"):
        load_pwoc3d(tmp_path / "dense.weights.h5")


@pytest.mark.multibackend
@pytest.mark.parametrize("deleted, received", [("kernel", 1), ("layer", 0)])
def test_a_file_short_of_one_kernel_is_refused_rather_than_leaving_its_placeholder(tmp_path, deleted, received):
    """The loader builds with zero kernels (`placeholder_kernels`); every one must be filled from the file."""
    small_model("fpn").save_weights(tmp_path / "fpn.weights.h5")
    kernels = [name for name, shape in loading._array_shapes(tmp_path / "fpn.weights.h5").items() if len(shape) == 4]
    with h5py.File(tmp_path / "fpn.weights.h5", "r+") as f:
        # The last kernel: the context network's, which the variant and width are not read from.
        del f[kernels[-1] if deleted == "kernel" else kernels[-1].rsplit("/vars/", 1)[0]]
    with pytest.raises(FormatError, match=f"(?s)fpn.weights.h5 is not a readable Keras weights file .*'conv7' expected 2 "
                                          f"variables, but received {received}"):
        load_pwoc3d(tmp_path / "fpn.weights.h5", PWOC3DConfig(variant="fpn", width=SMALL_WIDTH))
