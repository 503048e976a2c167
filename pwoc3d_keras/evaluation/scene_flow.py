"""Scene-flow evaluation of whole runs in NumPy, and a text table of the results.

The same figures as `pwoc3d_keras.training.metrics`, computed frame by frame
outside any Keras backend (in float64), for evaluation scripts and reports:
end-point errors (EPE) of D1 (d0), D2 (d1), Fl (u, v) and SF (the 4-vector),
and KITTI outlier rates (`pwoc3d_keras.evaluation.kitti`) over all pixels
and, where a foreground map is given, over background and foreground. Sums
and counts are pooled over all pixels of all frames, as the KITTI devkit does.
"""

import math

import numpy as np

from pwoc3d_keras.constants import KITTI_COMPONENTS
from pwoc3d_keras.evaluation.kitti import component_errors, outliers

_EPE_COLUMNS = tuple((f"epe_{c.lower()}", f"EPE {c}") for c in KITTI_COMPONENTS)
_OUTLIER_COLUMNS = tuple(
    (f"outliers_{c.lower()}{suffix}", f"{c}{label} %")
    for suffix, label in (("", ""), ("_bg", "-bg"), ("_fg", "-fg"))
    for c in KITTI_COMPONENTS
)


def _check(name, array, shape):
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {array.shape}")


class SceneFlowEvaluator:
    """Accumulates EPE and outlier sums over frames; `results()` gives the means.

    Call `update` once per frame with (height, width, 4) arrays u, v, d0, d1:
    the ground truth and the prediction in pixels and the validity (1 known);
    `foreground` (height, width), 1 = foreground, adds the "_bg" / "_fg"
    outlier rates. Give it for every frame or for none.
    """

    def __init__(self):
        self._sums = {}
        self._with_foreground = None
        self.num_frames = 0

    def _add(self, key, values, mask):
        total, count = self._sums.get(key, (0.0, 0))
        self._sums[key] = (total + float(np.sum(values[mask])), count + int(np.count_nonzero(mask)))

    def update(self, gt, valid, prediction, foreground=None):
        gt, valid, prediction = (np.asarray(a, np.float64) for a in (gt, valid, prediction))
        if gt.ndim != 3 or gt.shape[-1] != 4:
            raise ValueError(f"gt must have shape (height, width, 4); got {gt.shape}")
        _check("valid", valid, gt.shape)
        _check("prediction", prediction, gt.shape)
        if foreground is not None:
            foreground = np.asarray(foreground)
            _check("foreground", foreground, gt.shape[:2])
        if self._with_foreground is None:
            self._with_foreground = foreground is not None
        elif self._with_foreground != (foreground is not None):
            raise ValueError(
                f"frame {self.num_frames}: foreground given for {'all' if self._with_foreground else 'no'} "
                "earlier frames; give it for every frame or for none"
            )
        regions = {"": np.ones(gt.shape[:2], bool)}
        if foreground is not None:
            regions.update({"_bg": foreground <= 0.5, "_fg": foreground > 0.5})
        errors = component_errors(gt, valid, prediction)
        for component, (error, _, valid_pixels) in errors.items():
            name = component.lower()
            outlier = outliers(errors, component)
            self._add(f"epe_{name}", error, valid_pixels)
            for suffix, region in regions.items():
                self._add(f"outliers_{name}{suffix}", 100.0 * outlier, valid_pixels & region)
        self.num_frames += 1

    def results(self):
        """Dict of metric name (as `training.metrics.scene_flow_metrics`) -> mean; NaN where no pixel was valid."""
        return {key: total / count if count else math.nan for key, (total, count) in self._sums.items()}


def _cell(value):
    return "n/a" if value is None or math.isnan(value) else f"{value:.2f}"


def format_table(results_by_method):
    """Text table, one row per method and one column per metric any method reports.

    Args:
        results_by_method: {"PWOC-3D": evaluator.results(), "zero motion": ..., ...}.

    Returns:
        Aligned columns "EPE D1" ... "EPE SF" (pixels), "D1 %" ... "SF %" and,
        where present, "D1-bg %" ... "SF-fg %"; "n/a" for missing or undefined values.
    """
    if not results_by_method:
        raise ValueError("results_by_method is empty; give at least one method's results")
    keys = {key for results in results_by_method.values() for key in results}
    columns = [(key, header) for key, header in (*_EPE_COLUMNS, *_OUTLIER_COLUMNS) if key in keys]
    rows = [["method", *(header for _, header in columns)]]
    for method, results in results_by_method.items():
        rows.append([method, *(_cell(results.get(key)) for key, _ in columns)])
    return text_table(rows)


def text_table(rows):
    """Rows of strings (the first one the header) as aligned text: names left, figures right."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join([row[0].ljust(widths[0]), *(cell.rjust(w) for cell, w in zip(row[1:], widths[1:]))])
        for row in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)
