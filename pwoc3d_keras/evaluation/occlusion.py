"""How well the soft occlusion masks separate occluded from visible pixels, in NumPy.

The full PWOC-3D variant estimates, at pyramid level 2, a soft visibility mask
for each of the three views its features are warped from (right t, left t+1,
right t+1; 1 = the left-t pixel is visible there). Against the true masks of
the synthetic scenes, each mask is scored as a detector of occlusion:

    score = 1 - soft visibility, resized bilinearly to the ground truth's size
    positive = occluded (true visibility <= 0.5)

    AUC     = P(score of an occluded pixel > score of a visible one)
              + 1/2 P(equal), the area under the ROC curve;
    best F1 = max over thresholds t of 2 TP / (2 TP + FP + FN),
              with "score >= t" predicting occluded.

Pixels are pooled over all frames. Scores are counted in `SCORE_BINS` equal
bins of their log-odds log(score / (1 - score)) over [-LOG_ODDS_LIMIT,
LOG_ODDS_LIMIT] (`score_bins`), so ties are those within one bin and the
thresholds are the bin edges: exact for scores on the bin grid
(`bin_centres`), otherwise within about one bin's share of the pixels. Bins of
the log-odds rather than of the score: a trained network's masks sit within
1e-3 of 1 on almost every pixel (visibility 0.9996 where occluded against
0.9999 where not), which equal bins of [0, 1] would all count as one tie
(AUC 0.5) although they rank the pixels well. The limit, 17, is about the
log-odds of float32's smallest step below 1.
"""

import math

import cv2
import numpy as np

from pwoc3d_keras.contract import OCCLUSION_VIEWS
from pwoc3d_keras.evaluation.scene_flow import text_table

SCORE_BINS = 4096
LOG_ODDS_LIMIT = 17.0


def score_bins(scores):
    """The bin of each score in [0, 1]: equal bins of its log-odds, clipped to +-LOG_ODDS_LIMIT."""
    scores = np.asarray(scores, np.float64)
    with np.errstate(divide="ignore"):
        log_odds = np.log(scores) - np.log1p(-scores)
    position = (np.clip(log_odds, -LOG_ODDS_LIMIT, LOG_ODDS_LIMIT) + LOG_ODDS_LIMIT) / (2 * LOG_ODDS_LIMIT)
    return np.clip((position * SCORE_BINS).astype(np.int64), 0, SCORE_BINS - 1)


def bin_centres():
    """The score at the centre of each bin, (SCORE_BINS,): where the binned figures are exact."""
    log_odds = (np.arange(SCORE_BINS) + 0.5) / SCORE_BINS * 2 * LOG_ODDS_LIMIT - LOG_ODDS_LIMIT
    return 1.0 / (1.0 + np.exp(-log_odds))


def _histograms(scores, occluded):
    bins = score_bins(scores)
    positives = np.bincount(bins[occluded], minlength=SCORE_BINS)
    negatives = np.bincount(bins[~occluded], minlength=SCORE_BINS)
    return positives, negatives


def roc_auc(positives, negatives):
    """Area under the ROC curve from per-bin counts of positives and negatives (bins ascending in score)."""
    total_positive, total_negative = positives.sum(), negatives.sum()
    if total_positive == 0 or total_negative == 0:
        return math.nan
    negatives_below = np.cumsum(negatives) - negatives
    wins = np.sum(positives * (negatives_below + 0.5 * negatives))
    return float(wins / (float(total_positive) * float(total_negative)))


def best_f1(positives, negatives):
    """Largest F1 over the thresholds at the bin edges ("score >= edge" predicts positive)."""
    total_positive = positives.sum()
    if total_positive == 0:
        return math.nan
    true_positive = np.cumsum(positives[::-1])
    false_positive = np.cumsum(negatives[::-1])
    f1 = 2.0 * true_positive / (true_positive + false_positive + total_positive)
    return float(f1.max())


class OcclusionEvaluator:
    """Accumulates, per mask, histograms of occlusion scores; `results()` gives AUC and best F1.

    Call `update` once per frame with the true visibility (height, width, 3)
    and the estimated soft visibility (h, w, 3) in [0, 1], both in the order of
    `OCCLUSION_VIEWS`; the estimate may be at a lower resolution (level 2).
    """

    def __init__(self):
        self._positives = np.zeros((len(OCCLUSION_VIEWS), SCORE_BINS), np.int64)
        self._negatives = np.zeros((len(OCCLUSION_VIEWS), SCORE_BINS), np.int64)
        self.num_frames = 0

    def update(self, visibility, soft_visibility):
        visibility = np.asarray(visibility, np.float32)
        soft_visibility = np.asarray(soft_visibility, np.float32)
        views = len(OCCLUSION_VIEWS)
        if visibility.ndim != 3 or visibility.shape[-1] != views:
            raise ValueError(f"true visibility must have shape (height, width, {views}); got {visibility.shape}")
        if soft_visibility.ndim != 3 or soft_visibility.shape[-1] != views:
            raise ValueError(
                f"soft visibility must have shape (height, width, {views}); got {soft_visibility.shape}"
            )
        height, width = visibility.shape[:2]
        if soft_visibility.shape[:2] != (height, width):
            soft_visibility = cv2.resize(soft_visibility, (width, height), interpolation=cv2.INTER_LINEAR)
        scores = 1.0 - np.clip(soft_visibility, 0.0, 1.0)
        for index in range(views):
            positives, negatives = _histograms(scores[..., index].ravel(), visibility[..., index].ravel() <= 0.5)
            self._positives[index] += positives
            self._negatives[index] += negatives
        self.num_frames += 1

    def results(self):
        """{"occlusion_auc_<view>": AUC, "occlusion_f1_<view>": best F1} per view; NaN where undefined."""
        results = {}
        for index, view in enumerate(OCCLUSION_VIEWS):
            results[f"occlusion_auc_{view}"] = roc_auc(self._positives[index], self._negatives[index])
            results[f"occlusion_f1_{view}"] = best_f1(self._positives[index], self._negatives[index])
        return results


def format_occlusion_table(results_by_method):
    """Text table: one row per method with masks, the AUC and best F1 of each; "" if no method has masks."""
    columns = [(f"occlusion_{kind}_{view}", f"{label} {view}") for view in OCCLUSION_VIEWS
               for kind, label in (("auc", "AUC"), ("f1", "F1"))]
    rows = [["occlusion", *(header for _, header in columns)]]
    for method, results in results_by_method.items():
        if columns[0][0] in results:
            rows.append([method, *(_cell(results[key]) for key, _ in columns)])
    return text_table(rows) if len(rows) > 1 else ""


def _cell(value):
    return "n/a" if math.isnan(value) else f"{value:.3f}"
