"""Tests of `pwoc3d_keras.evaluation.scene_flow`: hand-computed frames, agreement with the Keras metrics."""

import math

import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.evaluation.scene_flow import SceneFlowEvaluator, format_table
from pwoc3d_keras.training.metrics import scene_flow_metrics

pytestmark = pytest.mark.multibackend


def _first_frame():
    """2x2: flow error 5 = |gt flow| (outlier, fg); d0 error 4 under 5 % of 100;
    d0 error 4 over 5 % of 5 with d1 unknown; nothing known."""
    gt = np.array([[[3, 4, 10, 20], [0, 0, 100, 50]], [[1, 1, 5, 5], [0, 0, 0, 0]]], float)
    prediction = np.array([[[0, 0, 10, 20], [0, 0, 96, 50]], [[1, 1, 1, 5], [7, 7, 7, 7]]], float)
    valid = np.array([[[1, 1, 1, 1], [1, 1, 1, 1]], [[1, 1, 1, 0], [0, 0, 0, 0]]], float)
    foreground = np.array([[1, 0], [0, 0]], float)
    return gt, valid, prediction, foreground


def _second_frame():
    """1x2, all known, background: d1 error 6 on gt 10 (outlier); exact pixel."""
    gt = np.array([[[0, 0, 20, 10], [2, 2, 2, 2]]], float)
    prediction = np.array([[[0, 0, 20, 16], [2, 2, 2, 2]]], float)
    return gt, np.ones_like(gt), prediction, np.zeros((1, 2))


def test_hand_computed_frame():
    evaluator = SceneFlowEvaluator()
    evaluator.update(*_first_frame())
    assert evaluator.results() == pytest.approx({
        "epe_d1": 8 / 3, "epe_d2": 0.0, "epe_fl": 5 / 3, "epe_sf": 4.5,
        "outliers_d1": 100 / 3, "outliers_d2": 0.0, "outliers_fl": 100 / 3, "outliers_sf": 50.0,
        "outliers_d1_bg": 50.0, "outliers_d2_bg": 0.0, "outliers_fl_bg": 0.0, "outliers_sf_bg": 0.0,
        "outliers_d1_fg": 0.0, "outliers_d2_fg": 0.0, "outliers_fl_fg": 100.0, "outliers_sf_fg": 100.0,
    })


def test_frames_are_pooled_by_pixel():
    evaluator = SceneFlowEvaluator()
    evaluator.update(*_first_frame())
    evaluator.update(*_second_frame())
    results = evaluator.results()
    assert evaluator.num_frames == 2
    # d1: errors 0, 0 (first frame), 6, 0 (second) over 4 valid pixels.
    assert results["epe_d2"] == pytest.approx(6 / 4)
    assert results["outliers_d2"] == pytest.approx(25.0)
    # SF: 1 outlier in 2 pixels, then 1 in 2.
    assert results["outliers_sf"] == pytest.approx(50.0)
    # The foreground holds one SF pixel (an outlier) only from the first frame.
    assert results["outliers_sf_fg"] == pytest.approx(100.0)
    assert results["outliers_sf_bg"] == pytest.approx(100 / 3)


def test_without_foreground_and_without_valid_pixels():
    gt, valid, prediction, _ = _first_frame()
    evaluator = SceneFlowEvaluator()
    evaluator.update(gt, np.zeros_like(valid), prediction)
    results = evaluator.results()
    assert not any(key.endswith(("_bg", "_fg")) for key in results)
    assert all(math.isnan(value) for value in results.values())


def test_bad_input_is_named():
    gt, valid, prediction, foreground = _first_frame()
    evaluator = SceneFlowEvaluator()
    with pytest.raises(ValueError, match=r"prediction.*\(2, 2, 4\).*\(1, 2, 4\)"):
        evaluator.update(gt, valid, prediction[:1])
    with pytest.raises(ValueError, match=r"foreground.*\(2, 2\).*\(2, 2, 1\)"):
        evaluator.update(gt, valid, prediction, foreground[..., None])
    evaluator.update(gt, valid, prediction, foreground)
    with pytest.raises(ValueError, match="frame 1.*every frame or for none"):
        evaluator.update(gt, valid, prediction)


def test_agrees_with_keras_metrics_on_random_frames():
    rng = np.random.default_rng(0)
    evaluator = SceneFlowEvaluator()
    metrics = scene_flow_metrics(("all", "bg", "fg"))
    for _ in range(3):
        gt = rng.normal(scale=8.0, size=(2, 5, 6, 4)).astype(np.float32)
        gt[..., 2:4] = np.abs(gt[..., 2:4]) + 1.0
        prediction = (gt + rng.normal(scale=4.0, size=gt.shape)).astype(np.float32)
        valid = (rng.random(gt.shape) < 0.8).astype(np.float32)
        valid[..., 1] = valid[..., 0]
        foreground = (rng.random(gt.shape[:3]) < 0.4).astype(np.float32)
        for b in range(gt.shape[0]):
            evaluator.update(gt[b], valid[b], prediction[b], foreground[b])
        y_true = np.concatenate([gt, valid, foreground[..., None]], axis=-1)
        for metric in metrics:
            metric.update_state(y_true, prediction)
    keras_results = {metric.name: float(ops.convert_to_numpy(metric.result())) for metric in metrics}
    numpy_results = evaluator.results()
    assert set(keras_results) <= set(numpy_results)
    for name, value in keras_results.items():
        assert value == pytest.approx(numpy_results[name], rel=1e-5), name


def test_format_table():
    pwoc = SceneFlowEvaluator()
    pwoc.update(*_first_frame())
    zero = SceneFlowEvaluator()
    gt, valid, _, foreground = _first_frame()
    zero.update(gt, valid, np.zeros_like(gt), foreground)
    results_by_method = {"PWOC-3D": pwoc.results(), "zero motion": zero.results(), "flow only": {"epe_fl": 1.5}}
    table = format_table(results_by_method)
    lines = table.splitlines()
    assert lines[0].split() == [
        "method", "EPE", "D1", "EPE", "D2", "EPE", "Fl", "EPE", "SF",
        "D1", "%", "D2", "%", "Fl", "%", "SF", "%",
        "D1-bg", "%", "D2-bg", "%", "Fl-bg", "%", "SF-bg", "%",
        "D1-fg", "%", "D2-fg", "%", "Fl-fg", "%", "SF-fg", "%",
    ]
    assert set(lines[1]) == {"-"}
    assert len({len(line) for line in lines}) == 1
    assert lines[2].split()[:9] == [
        "PWOC-3D", "2.67", "0.00", "1.67", "4.50", "33.33", "0.00", "33.33", "50.00"
    ]
    assert lines[3].startswith("zero motion")
    assert lines[4].split()[:5] == ["flow", "only", "n/a", "n/a", "1.50"]
    assert "EPE" not in format_table({"x": {"outliers_sf": 1.0}}).replace("n/a", "")
    with pytest.raises(ValueError, match="empty"):
        format_table({})
