"""Score a model over a dataset split next to the zero-motion estimate, frame by frame."""

import numpy as np
import keras

from pwoc3d_keras.contract import (
    GT_OBJECT_MAP,
    GT_OCCLUSION,
    GT_SCENE_FLOW,
    GT_VALID,
    PRED_OCCLUSION,
    PRED_SCENE_FLOW,
)
from pwoc3d_keras.evaluation.occlusion import OcclusionEvaluator, format_occlusion_table
from pwoc3d_keras.evaluation.scene_flow import SceneFlowEvaluator, format_table
from pwoc3d_keras.inference.predictor import Predictor

MODEL_ROW = "PWOC-3D"
ZERO_ROW = "zero motion"


def score(model, source, limit=None, methods=None, verbose=1):
    """EPE and outlier rates of `model` and of zero motion over `source`.

    Args:
        model: a PWOC-3D model, or None to score only `methods` and zero motion.
        source: a dataset sequence whose samples carry `scene_flow` and `valid`;
            with `object_map`, the rates are also split into background and foreground.
        limit: score the first `limit` samples only.
        methods: optional {row name: function(sample) -> (height, width, 4)}
            of further estimates (e.g. a classical baseline).
        verbose: show a progress bar.

    Returns:
        {row name: SceneFlowEvaluator.results()} for `scene_flow.format_table`,
        "PWOC-3D" first, "zero motion" last. Where the samples carry true
        occlusion masks and the model estimates them, the model's row also
        holds `OcclusionEvaluator.results()` (`format_occlusion_table`).
    """
    if GT_SCENE_FLOW not in source.sample_keys:
        raise ValueError(f"the samples carry no ground truth (keys {tuple(source.sample_keys)}); choose a split with it")
    estimators = {}
    occlusion = OcclusionEvaluator() if GT_OCCLUSION in source.sample_keys else None
    if model is not None:
        predictor = Predictor(model)

        def estimate(sample):
            result = predictor.predict_batch([sample])[0]
            if occlusion is not None and PRED_OCCLUSION in result:
                occlusion.update(sample[GT_OCCLUSION], result[PRED_OCCLUSION])
            return result[PRED_SCENE_FLOW]

        estimators[MODEL_ROW] = estimate
    estimators.update(methods or {})
    estimators[ZERO_ROW] = lambda sample: np.zeros_like(sample[GT_SCENE_FLOW])
    evaluators = {name: SceneFlowEvaluator() for name in estimators}
    count = len(source) if limit is None else min(limit, len(source))
    progress = keras.utils.Progbar(count, unit_name="frame", verbose=1 if verbose else 0)
    for index in range(count):
        sample = source[index]
        foreground = sample.get(GT_OBJECT_MAP)
        for name, estimate in estimators.items():
            evaluators[name].update(sample[GT_SCENE_FLOW], sample[GT_VALID], estimate(sample), foreground)
        progress.update(index + 1)
    results = {name: evaluator.results() for name, evaluator in evaluators.items()}
    if occlusion is not None and occlusion.num_frames:
        results[MODEL_ROW].update(occlusion.results())
    return results


def format_results(results):
    """The text of `score`'s results: the scene-flow table and, where there are occlusion scores, theirs."""
    return "\n\n".join(part for part in (format_table(results), format_occlusion_table(results)) if part)
