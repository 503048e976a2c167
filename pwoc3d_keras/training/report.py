"""The end of a training run: its scores on the validation split, pictures and where everything is.

`train` calls `write_report` once the last stage has fitted, so that the
Python API leaves the same files as `pwoc3d train`, which prints the
report's `summary()`. The output folder then also holds:

    results.txt          the tables of `scoring.format_results` (EPE, outlier rates, occlusion scores);
                         for a validation split without ground truth (a folder of stereo
                         sequences), the photometric error instead (`format_photometric`)
    pictures/            `save_visualization` of the first validation sample
"""

import dataclasses
import os

import keras
import numpy as np

from pwoc3d_keras.contract import GT_SCENE_FLOW, GT_VALID, IMAGE_KEYS, OCCLUSION_VIEWS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.evaluation.opencv_baseline import OPENCV_ROW, opencv_scene_flow
from pwoc3d_keras.evaluation.scoring import MODEL_ROW, ZERO_ROW, format_results, score
from pwoc3d_keras.inference.predictor import Predictor
from pwoc3d_keras.io.atomic import atomic_open
from pwoc3d_keras.training.callbacks import BEST_WEIGHTS, TRAINING_LOG, tensorboard_available
from pwoc3d_keras.training.self_supervised import photometric_scores
from pwoc3d_keras.visualization import save_visualization

RESULTS_FILE = "results.txt"
PICTURE_FOLDER = "pictures"


@dataclasses.dataclass(frozen=True)
class TrainingReport:
    """What a training run hands back.

    Attributes:
        model: the trained model (the "fpn" one if a staged run's budget ran
            out in its first stage).
        history: the Keras `History` of the last fit.
        output_dir: the run's folder.
        results: {row name: metrics} of `evaluation.scoring.score` on the
            validation split ("PWOC-3D", baselines, "zero motion"), or None
            where the run was not scored (`train(evaluate=False)`, or a
            process other than the chief).
        table: the text of `results.txt`, or None with `results`.
        pictures: the picture files written, the overview last; () without scores.
    """

    model: object
    history: object
    output_dir: str
    results: dict | None = None
    table: str | None = None
    pictures: tuple = ()

    @property
    def files(self):
        """{what: path} of the run's files, in the order `summary` lists them."""
        files = {"results table": os.path.join(self.output_dir, RESULTS_FILE)} if self.table is not None else {}
        files["best weights"] = os.path.join(self.output_dir, BEST_WEIGHTS)
        files["training log"] = os.path.join(self.output_dir, TRAINING_LOG)
        return files

    def summary(self):
        """The report as `pwoc3d train` prints it: the tables, then where each file is and how to go on."""
        lines = [self.table, ""] if self.table is not None else []
        lines += [f"{what + ':':<16}{path}" for what, path in self.files.items()]
        if tensorboard_available():
            lines.append(f"{'TensorBoard:':<16}tensorboard --logdir {os.path.join(self.output_dir, 'logs')}")
        if self.pictures:
            lines.append(f"{'pictures:':<16}{self.pictures[-1]} and {len(self.pictures) - 1} more in "
                         f"{os.path.dirname(self.pictures[-1])}")
        lines.append(f"{'resume/extend:':<16}rerun with the same output folder ({self.output_dir})")
        return "\n".join(lines)


def write_report(model, history, recipe, val_source, output_dir, verbose=1):
    """Score `model` on `val_source`, write `results.txt` and the pictures; the `TrainingReport`.

    On the synthetic scenes, which have no published results, the OpenCV
    SGBM + DIS baseline is scored beside the model to show what a good row
    looks like. Without ground truth in `val_source` the model and zero
    motion are scored by their photometric error (`photometric_results`).
    `verbose` shows the scoring's progress bar.
    """
    has_ground_truth = GT_SCENE_FLOW in val_source.sample_keys
    if has_ground_truth:
        baseline = {OPENCV_ROW: opencv_scene_flow} if recipe.dataset == "synthetic" else None
        results = score(model, val_source, methods=baseline, verbose=verbose)
        table = format_results(results)
    else:
        results = photometric_results(model, val_source, verbose=verbose)
        table = format_photometric(results)
    with atomic_open(os.path.join(output_dir, RESULTS_FILE), "w") as f:
        f.write(table + "\n")
    sample = val_source[0]
    prediction = Predictor(model).predict_batch([sample])[0]
    pictures = save_visualization(os.path.join(output_dir, PICTURE_FOLDER), "val_000", sample,
                                  prediction[PRED_SCENE_FLOW], occlusion=prediction.get(PRED_OCCLUSION),
                                  ground_truth=sample.get(GT_SCENE_FLOW), valid=sample.get(GT_VALID))
    return TrainingReport(model, history, output_dir, results, table, tuple(pictures))


def photometric_results(model, source, verbose=1):
    """{row: scores} of `self_supervised.photometric_scores` averaged over `source`: "PWOC-3D" and "zero motion".

    Each sample's prediction at its own size; the zero-motion row shows what
    the images' differences are before any motion is explained.
    """
    predictor = Predictor(model)
    rows = {MODEL_ROW: [], ZERO_ROW: []}
    progress = keras.utils.Progbar(len(source), verbose=verbose, unit_name="frame")
    for index in range(len(source)):
        sample = source[index]
        images = {key: sample[key][None] for key in IMAGE_KEYS}
        scene_flow = predictor.predict_batch([sample])[0][PRED_SCENE_FLOW][None]
        rows[MODEL_ROW].append(photometric_scores(images, scene_flow))
        rows[ZERO_ROW].append(photometric_scores(images, np.zeros_like(scene_flow)))
        progress.update(index + 1)
    return {row: {key: float(np.mean([scores[key] for scores in runs])) for key in runs[0]}
            for row, runs in rows.items()}


def format_photometric(results):
    """The text of `photometric_results`: per warped view, the census distance and the share of visible pixels."""
    header = f"{'':<14}" + "".join(f"{'census ' + view:>18}" for view in OCCLUSION_VIEWS) + "".join(
        f"{'visible ' + view:>18}" for view in OCCLUSION_VIEWS)
    lines = ["photometric error on the held-out frames (census distance over visible pixels, 0..1; no ground truth)",
             header]
    for row, scores in results.items():
        lines.append(f"{row:<14}" + "".join(f"{scores['census_' + view]:>18.4f}" for view in OCCLUSION_VIEWS)
                     + "".join(f"{scores['visible_' + view]:>18.3f}" for view in OCCLUSION_VIEWS))
    return "\n".join(lines)
