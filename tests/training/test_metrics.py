"""Tests of `pwoc3d_keras.training.metrics`: a hand-computed frame and NumPy loops."""

import keras
import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.contract import PRED_SCENE_FLOW
from pwoc3d_keras.training.losses import FineTuningLoss
from pwoc3d_keras.training.metrics import EndPointError, OutlierRate, scene_flow_metrics

pytestmark = pytest.mark.multibackend


def _hand_frame():
    """One 2x2 frame (batch 1) whose errors are worked out in HAND_RESULTS."""
    gt = np.array([[[3, 4, 10, 20], [0, 0, 100, 50]], [[1, 1, 5, 5], [0, 0, 0, 0]]], np.float32)
    prediction = np.array([[[0, 0, 10, 20], [0, 0, 96, 50]], [[1, 1, 1, 5], [7, 7, 7, 7]]], np.float32)
    valid = np.array([[[1, 1, 1, 1], [1, 1, 1, 1]], [[1, 1, 1, 0], [0, 0, 0, 0]]], np.float32)
    foreground = np.array([[[1], [0]], [[0], [0]]], np.float32)
    return np.concatenate([gt, valid, foreground], axis=-1)[None], prediction[None]


# (0, 0): flow error 5 = |gt flow| (outlier), disparities exact, fg.
# (0, 1): d0 error 4 > 3 px but < 5 % of 100 (no outlier).
# (1, 0): d0 error 4 > 3 px and > 5 % of 5 (outlier); d1 unknown, so no SF.
# (1, 1): nothing known.
HAND_RESULTS = {
    "epe_d1": 8 / 3, "epe_d2": 0.0, "epe_fl": 5 / 3, "epe_sf": 4.5,
    "outliers_d1": 100 / 3, "outliers_d2": 0.0, "outliers_fl": 100 / 3, "outliers_sf": 50.0,
    "outliers_d1_bg": 50.0, "outliers_d2_bg": 0.0, "outliers_fl_bg": 0.0, "outliers_sf_bg": 0.0,
    "outliers_d1_fg": 0.0, "outliers_d2_fg": 0.0, "outliers_fl_fg": 100.0, "outliers_sf_fg": 100.0,
}


def _value(metric):
    return float(ops.convert_to_numpy(metric.result()))


def _results(metrics, y_true, y_pred):
    for metric in metrics:
        metric.update_state(y_true, y_pred)
    return {metric.name: _value(metric) for metric in metrics}


def test_hand_computed_frame():
    y_true, y_pred = _hand_frame()
    results = _results(scene_flow_metrics(("all", "bg", "fg")), y_true, y_pred)
    assert results == pytest.approx(HAND_RESULTS, abs=1e-5)


def _reference(y_true, y_pred, component, region, outliers):
    """NumPy loop over pixels of the KITTI definitions."""
    total, count = 0.0, 0
    for b, i, j in np.ndindex(y_true.shape[:3]):
        gt, valid, pred = y_true[b, i, j, 0:4], y_true[b, i, j, 4:8], y_pred[b, i, j]
        foreground = y_true[b, i, j, 8] == 1
        if (region == "fg" and not foreground) or (region == "bg" and foreground):
            continue
        checks = {
            "D1": ([2], abs(gt[2] - pred[2]), abs(gt[2])),
            "D2": ([3], abs(gt[3] - pred[3]), abs(gt[3])),
            "Fl": ([0, 1], np.hypot(*(gt[0:2] - pred[0:2])), np.hypot(*gt[0:2])),
        }
        if component == "SF":
            if not np.all(valid == 1):
                continue
            flagged = any(e > 3 and e > 0.05 * m for _, e, m in checks.values())
            value = 100.0 * flagged if outliers else np.sqrt(np.sum((gt - pred) ** 2))
        else:
            channels, error, magnitude = checks[component]
            if not np.all(valid[channels] == 1):
                continue
            value = 100.0 * (error > 3 and error > 0.05 * magnitude) if outliers else error
        total += value
        count += 1
    return total / count


def _random_batch(rng, batch=2, size=(6, 7)):
    gt = rng.normal(scale=8.0, size=(batch, *size, 4))
    gt[..., 2:4] = np.abs(gt[..., 2:4]) + 1.0
    prediction = gt + rng.normal(scale=4.0, size=gt.shape)
    valid = (rng.random((batch, *size, 4)) < 0.8).astype(np.float64)
    valid[..., 1] = valid[..., 0]
    foreground = (rng.random((batch, *size, 1)) < 0.4).astype(np.float64)
    return np.concatenate([gt, valid, foreground], axis=-1).astype(np.float32), prediction.astype(np.float32)


@pytest.mark.parametrize("region", ["all", "bg", "fg"])
@pytest.mark.parametrize("component", ["D1", "D2", "Fl", "SF"])
def test_random_batches_match_numpy_and_pool_pixels(component, region):
    rng = np.random.default_rng(0)
    batches = [_random_batch(rng), _random_batch(rng, batch=1)]
    y_true = np.concatenate([b[0] for b in batches])
    y_pred = np.concatenate([b[1] for b in batches])
    for metric_class, outliers in ((EndPointError, False), (OutlierRate, True)):
        metric = metric_class(component, region)
        for batch_true, batch_pred in batches:
            metric.update_state(batch_true, batch_pred)
        expected = _reference(y_true, y_pred, component, region, outliers)
        assert _value(metric) == pytest.approx(expected, rel=1e-5)


def test_reset_state_and_no_valid_pixel():
    y_true, y_pred = _hand_frame()
    metric = OutlierRate("SF")
    metric.update_state(y_true, y_pred)
    metric.reset_state()
    assert _value(metric) == 0.0
    y_true[..., 4:8] = 0.0
    metric.update_state(y_true, y_pred)
    assert _value(metric) == 0.0


def test_sample_weight_weights_whole_samples():
    rng = np.random.default_rng(1)
    y_true, y_pred = _random_batch(rng)
    weighted = EndPointError("Fl")
    weighted.update_state(y_true, y_pred, sample_weight=np.array([0.0, 1.0], np.float32))
    second_only = EndPointError("Fl")
    second_only.update_state(y_true[1:], y_pred[1:])
    assert _value(weighted) == pytest.approx(_value(second_only), rel=1e-6)


def test_names_and_bad_arguments():
    names = [metric.name for metric in scene_flow_metrics(("all", "fg"))]
    assert names == [
        "epe_d1", "epe_d2", "epe_fl", "epe_sf",
        "outliers_d1", "outliers_d2", "outliers_fl", "outliers_sf",
        "outliers_d1_fg", "outliers_d2_fg", "outliers_fl_fg", "outliers_sf_fg",
    ]
    with pytest.raises(ValueError, match="'OF'"):
        EndPointError("OF")
    with pytest.raises(ValueError, match="'occluded'"):
        OutlierRate("D1", "occluded")
    with pytest.raises(ValueError, match=r"\(1, 2, 2, 9\).*\(1, 4, 4, 4\)"):
        EndPointError("D1").update_state(np.zeros((1, 2, 2, 9), "float32"), np.zeros((1, 4, 4, 4), "float32"))


@pytest.mark.parametrize(
    "metric", [EndPointError("SF"), OutlierRate("D2", "bg", name="d2_bg")], ids=["epe", "outliers"]
)
def test_serialization_round_trip(metric):
    restored = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(metric))
    assert type(restored) is type(metric)
    assert restored.get_config() == metric.get_config()


@pytest.mark.filterwarnings("ignore:Gradients do not exist")
def test_compiled_metrics_on_the_scene_flow_output():
    keras.utils.set_random_seed(0)
    rng = np.random.default_rng(2)
    images = rng.random((3, 6, 7, 3)).astype(np.float32)
    y_true, _ = _random_batch(rng, batch=3)
    inputs = keras.Input((6, 7, 3))
    # A second output without loss or metric, as the network's levels: Keras
    # then prefixes the metric names with the output's.
    outputs = {
        PRED_SCENE_FLOW: keras.layers.Conv2D(4, 3, padding="same", name=PRED_SCENE_FLOW)(inputs),
        "level_2": keras.layers.Conv2D(4, 3, strides=4, padding="same", name="level_2")(inputs),
    }
    model = keras.Model(inputs, outputs)
    model.compile(
        "adam", loss={PRED_SCENE_FLOW: FineTuningLoss()}, metrics={PRED_SCENE_FLOW: scene_flow_metrics(("all", "fg"))}
    )
    # With compiled metrics Keras 3.15 looks up a target for every output
    # (KeyError otherwise), even one without loss or metric, which ignores it.
    targets = {PRED_SCENE_FLOW: y_true, "level_2": y_true}
    model.fit(images, targets, batch_size=2, epochs=1, verbose=0)
    y_pred = model.predict(images, verbose=0)[PRED_SCENE_FLOW]
    results = model.evaluate(images, targets, batch_size=2, verbose=0, return_dict=True)
    epe_fl = _reference(y_true, y_pred, "Fl", "all", False)
    outliers_d1_fg = _reference(y_true, y_pred, "D1", "fg", True)
    assert results[f"{PRED_SCENE_FLOW}_epe_fl"] == pytest.approx(epe_fl, rel=1e-4)
    assert results[f"{PRED_SCENE_FLOW}_outliers_d1_fg"] == pytest.approx(outliers_d1_fg, abs=1e-3)
