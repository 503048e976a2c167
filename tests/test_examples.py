"""Tests of `examples/scene_flow_head.py`: PWOC3DLayer inside a user model trains, saves and reloads."""

import importlib.util
import pathlib

import numpy as np
import pytest

pytestmark = [pytest.mark.multibackend, pytest.mark.large]

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "scene_flow_head.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("scene_flow_head", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def trained(example, tmp_path_factory):
    import keras

    from small_networks import small_config

    model = example.build_moving_object_model(small_config("basic"), trainable_pwoc3d=False)
    inputs, targets = example.synthetic_batch(2, 64, 64)
    head_weights = [keras.ops.convert_to_numpy(w) for w in model.trainable_weights]
    history = example.train(model, inputs, targets, steps=2)
    reloaded = example.save_and_reload(model, tmp_path_factory.mktemp("example") / "moving.keras")
    return model, reloaded, inputs, targets, history, head_weights


def test_fit_trains_only_the_head_with_a_finite_loss(trained):
    import keras

    model, _, _, targets, history, head_weights = trained
    assert targets.shape == (2, 64, 64, 1) and 0 < targets.mean() < 1
    assert np.all(np.isfinite(history.history["loss"]))
    assert len(model.trainable_weights) == 6  # three convolutions of the head, kernel and bias
    after = [keras.ops.convert_to_numpy(w) for w in model.trainable_weights]
    assert any(not np.array_equal(a, b) for a, b in zip(after, head_weights))


def test_reloaded_model_gives_identical_outputs(trained):
    model, reloaded, inputs, _, _, _ = trained
    first = {key: value[:1] for key, value in inputs.items()}
    output = model.predict(first, verbose=0)
    assert output.shape == (1, 64, 64, 1) and np.all((output > 0) & (output < 1))
    # Equal up to the run-to-run round-off of multi-threaded float reductions.
    np.testing.assert_allclose(reloaded.predict(first, verbose=0), output, rtol=0, atol=1e-6)


def test_reloaded_model_keeps_pwoc3d_frozen(trained):
    _, reloaded, _, _, _, _ = trained
    assert len(reloaded.trainable_weights) == 6
