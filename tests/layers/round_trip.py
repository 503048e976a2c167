"""The serialization check every layer test runs."""

import numpy as np

import keras
from keras import ops


def assert_layer_round_trips(layer, arrays, tmp_path):
    """Equal config, and equal outputs from `from_config` and from a saved .keras model.

    `arrays` are the layer's inputs (a list of NumPy arrays with a batch axis).
    """
    inputs = [ops.convert_to_tensor(a) for a in arrays]
    expected = ops.convert_to_numpy(layer(inputs))
    clone = layer.__class__.from_config(layer.get_config())
    assert clone.get_config() == layer.get_config()
    # A config rebuilds the layer; its weights travel separately.
    clone.build([a.shape for a in arrays])
    clone.set_weights(layer.get_weights())
    np.testing.assert_array_equal(ops.convert_to_numpy(clone(inputs)), expected)

    name = layer.__class__.__name__
    assert keras.saving.get_registered_name(layer.__class__) == f"pwoc3d>{name}"
    symbolic = [keras.Input(shape=a.shape[1:]) for a in arrays]
    keras.Model(symbolic, layer(symbolic)).save(tmp_path / f"{name}.keras")
    loaded = keras.saving.load_model(tmp_path / f"{name}.keras")
    np.testing.assert_array_equal(ops.convert_to_numpy(loaded(inputs)), expected)
