"""Tests of `pwoc3d_keras.layers.cost_volume` against NumPy loops written from the reference.

The loops follow the channel layout of the reference document: 1D channel
i = 0..2r compares f1(x, y) with w(x - i, y); 2D channel (a + r) * (2r + 1) + (b + r)
compares f1(x, y) with w(x + b, y + a); w is zero outside the map. Ours is
the channel sum divided by sqrt(C); the authors' the channel mean divided by
the channel count K of the volume.
"""

import keras
import numpy as np
import pytest
from keras import ops

from backend_gradients import central_differences, gradient
from pwoc3d_keras.layers import cost_volume
from pwoc3d_keras.layers.cost_volume import (
    FORMS,
    CostVolume,
    authors_cost_volume_factor,
    correlation,
    cost_volume_form,
    displacements,
    fastest_form,
)
from round_trip import assert_layer_round_trips

pytestmark = pytest.mark.multibackend


def _match(features, warped, b, y, x, yy, xx):
    """Channel mean of f1(x, y) * w(xx, yy), zero where (xx, yy) lies outside the map."""
    if 0 <= yy < warped.shape[1] and 0 <= xx < warped.shape[2]:
        return np.mean(features[b, y, x].astype(np.float64) * warped[b, yy, xx])
    return 0.0


def _authors_1d(features, warped, search_range):
    """The authors' 1D volume: channel means divided by K = 2r + 1."""
    count = 2 * search_range + 1
    out = np.zeros(features.shape[:3] + (count,))
    for b, y, x in np.ndindex(features.shape[:3]):
        for i in range(count):
            out[b, y, x, i] = _match(features, warped, b, y, x, y, x - i) / count
    return out


def _authors_2d(features, warped, search_range):
    """The authors' 2D volume: channel means divided by K = (2r + 1)^2."""
    side = 2 * search_range + 1
    out = np.zeros(features.shape[:3] + (side * side,))
    for b, y, x in np.ndindex(features.shape[:3]):
        for a in range(-search_range, search_range + 1):
            for c in range(-search_range, search_range + 1):
                channel = (a + search_range) * side + (c + search_range)
                out[b, y, x, channel] = _match(features, warped, b, y, x, y + a, x + c) / side**2
    return out


AUTHORS = {1: _authors_1d, 2: _authors_2d}


def _reference(dimension, features, warped, search_range):
    """Ours from the loops: channel sum / sqrt(C) = channel mean * sqrt(C)."""
    mean_over_k = AUTHORS[dimension](features, warped, search_range)
    count = (2 * search_range + 1) ** dimension
    return mean_over_k * count * np.sqrt(features.shape[-1])


def _cost_volume(features, warped, search_range, dimension, training=None):
    layer = CostVolume(search_range=search_range, dimension=dimension)
    inputs = [ops.convert_to_tensor(features), ops.convert_to_tensor(warped)]
    return ops.convert_to_numpy(layer(inputs, training=training))


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("search_range", [4, 2])
@pytest.mark.parametrize("dimension", [1, 2])
def test_matches_numpy_loop(dimension, search_range, form):
    rng = np.random.default_rng(dimension * 10 + search_range)
    # Fewer rows than the 2D search reaches, so some offsets see no pixel at all.
    features, warped = rng.normal(size=(2, 2, 5, 11, 3)).astype(np.float32)
    expected = _reference(dimension, features, warped, search_range)
    offsets = displacements(search_range, dimension)
    volume = correlation(ops.convert_to_tensor(features), ops.convert_to_tensor(warped), offsets, form=form)
    np.testing.assert_allclose(ops.convert_to_numpy(volume), expected, atol=1e-5)


@pytest.mark.parametrize("training", [True, False, None])
def test_the_layer_computes_the_loop_in_training_and_inference(training):
    rng = np.random.default_rng(3)
    features, warped = rng.normal(size=(2, 1, 6, 13, 8)).astype(np.float32)
    volume = _cost_volume(features, warped, 4, 2, training=training)
    np.testing.assert_allclose(volume, _reference(2, features, warped, 4), atol=1e-5)


def test_training_takes_the_stacked_form_and_inference_the_backends_faster_one():
    assert fastest_form(True) == "stacked"
    expected = "stacked" if keras.backend.backend() == "jax" else "sliced"
    assert fastest_form(False) == fastest_form(None) == expected


@pytest.mark.parametrize("form", FORMS)
def test_a_form_asked_for_wins_over_the_rule_and_ends_with_its_context(form):
    rule = fastest_form(False)
    with cost_volume_form(form):
        assert fastest_form(True) == fastest_form(False) == form
    assert (fastest_form(True), fastest_form(False)) == ("stacked", rule)


def test_an_unknown_form_is_refused():
    with pytest.raises(ValueError, match="form must be one of"):
        with cost_volume_form("dense"):
            pass
    features = ops.zeros((1, 2, 3, 4))
    with pytest.raises(ValueError, match="form must be one of \\('stacked', 'sliced'\\), got 'dense'"):
        correlation(features, features, displacements(1, 1), form="dense")


@pytest.mark.parametrize("dimension", [1, 2])
def test_authors_factor_turns_ours_into_the_authors_volume(dimension):
    """The factor the checkpoint loader folds into the estimators' kernels."""
    rng = np.random.default_rng(dimension)
    features, warped = rng.normal(size=(2, 1, 6, 11, 5)).astype(np.float32)
    offsets = displacements(4, dimension)
    volume = _cost_volume(features, warped, 4, dimension)
    factor = authors_cost_volume_factor(features.shape[-1], offsets)
    np.testing.assert_allclose(volume * factor, AUTHORS[dimension](features, warped, 4), atol=1e-7)


def _unit_features(rng, shape):
    """Random features of unit norm per pixel: a pixel correlates best with itself."""
    features = rng.normal(size=shape)
    return (features / np.linalg.norm(features, axis=-1, keepdims=True)).astype(np.float32)


def test_1d_peak_of_a_shifted_copy_is_at_its_disparity():
    rng = np.random.default_rng(5)
    features = _unit_features(rng, (1, 4, 12, 8))
    disparity = 3
    # w(x') = f1(x' + 3), so f1(x) is found at w(x - 3): channel 3.
    warped = np.roll(features, -disparity, axis=2)
    volume = _cost_volume(features, warped, 4, 1)
    inside = volume[:, :, disparity:]
    assert np.all(np.argmax(inside, axis=-1) == disparity)
    np.testing.assert_allclose(inside[..., disparity], 1.0 / np.sqrt(8), rtol=1e-5)


def test_2d_peak_of_a_shifted_copy_is_at_its_offset():
    rng = np.random.default_rng(6)
    features = _unit_features(rng, (1, 10, 12, 8))
    dy, dx = -2, 3
    # w(x', y') = f1(x' - 3, y' + 2), so f1(x, y) is found at w(x + 3, y - 2).
    warped = np.roll(features, (dy, dx), axis=(1, 2))
    volume = _cost_volume(features, warped, 4, 2)
    channel = (dy + 4) * 9 + (dx + 4)
    inside = volume[:, -dy:, : 12 - dx]
    assert np.all(np.argmax(inside, axis=-1) == channel)
    np.testing.assert_allclose(inside[..., channel], 1.0 / np.sqrt(8), rtol=1e-5)


def test_displacements_rejects_a_third_dimension():
    with pytest.raises(ValueError, match="dimension must be 1 or 2, got 3"):
        displacements(4, 3)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("argument", ["features", "warped"])
@pytest.mark.parametrize("dimension", [1, 2])
def test_gradient_matches_finite_differences(dimension, argument, form):
    rng = np.random.default_rng(7)
    features, warped = rng.normal(size=(2, 1, 3, 4, 2)).astype(np.float32)
    offsets = displacements(2, dimension)
    weights = ops.convert_to_tensor(rng.normal(size=(1, 3, 4, len(offsets))).astype(np.float32))
    if argument == "features":
        point, other = features, ops.convert_to_tensor(warped)

        def fn(tensor):
            return ops.sum(correlation(tensor, other, offsets, form=form) * weights)
    else:
        point, other = warped, ops.convert_to_tensor(features)

        def fn(tensor):
            return ops.sum(correlation(other, tensor, offsets, form=form) * weights)

    np.testing.assert_allclose(gradient(fn, point), central_differences(fn, point, 1e-2), atol=1e-4)


@pytest.mark.parametrize("written_out", [True, False])
@pytest.mark.parametrize("argument", ["features", "warped"])
@pytest.mark.parametrize("dimension", [1, 2])
def test_stacked_gradient_equals_the_sliced_forms_automatic_one(dimension, argument, written_out, monkeypatch):
    # The stacked form's gradient, written out or the backend's (whichever
    # this backend uses, and the other), against the backend's autodiff of the
    # sliced form. Two images, 3 rows (fewer than the 2D search reaches) and 7
    # columns, so offsets that leave the map on every side count.
    monkeypatch.setattr(cost_volume, "written_out_gradient", lambda: written_out)
    rng = np.random.default_rng(11)
    features, warped = rng.normal(size=(2, 2, 3, 7, 5)).astype(np.float32)
    offsets = displacements(4, dimension)
    weights = ops.convert_to_tensor(rng.normal(size=(2, 3, 7, len(offsets))).astype(np.float32))
    point = {"features": features, "warped": warped}[argument]

    def fn(form):
        def loss(tensor):
            inputs = {"features": features, "warped": warped, argument: tensor}
            return ops.sum(correlation(inputs["features"], inputs["warped"], offsets, form=form) * weights)

        return loss

    np.testing.assert_allclose(gradient(fn("stacked"), point), gradient(fn("sliced"), point), rtol=1e-5, atol=1e-5)


def test_config_round_trip_and_keras_file(tmp_path):
    features, warped = np.random.default_rng(8).normal(size=(2, 2, 5, 7, 3)).astype(np.float32)
    assert_layer_round_trips(CostVolume(search_range=2, dimension=1, name="cost_1d"), [features, warped], tmp_path)
