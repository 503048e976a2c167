"""Error maps against ground truth, as drawn by the KITTI devkit.

Per valid pixel, with E the end-point error (flow: |estimate - gt| of the
vector; disparity: the absolute difference) and M the ground-truth magnitude
(flow: |(u, v)|; disparity: |d|):

    n = min(E / 3, 20 * E / M)

is 1 exactly at the KITTI outlier threshold (3 px or 5 %, whichever is
larger). `n` is coloured with the devkit's 10-bin log table, bins doubling
from [0, 1/16) (dark blue) to [16, inf) (dark red). Invalid pixels are black.

The plain outlier map draws KITTI outliers (E > 3 px and E > 5 % of M,
`evaluation.kitti.is_outlier`) red, inliers blue and invalid pixels black.
"""

import numpy as np

from pwoc3d_keras.constants import OUTLIER_FRACTION, OUTLIER_PIXELS
from pwoc3d_keras.evaluation.kitti import is_outlier
from pwoc3d_keras.visualization import _checks

# Lower bound of each bin of n, and its RGB colour (KITTI devkit `LC` table).
_LOG_BIN_STARTS = np.array([0, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1, 2, 4, 8, 16], dtype=np.float64)
_LOG_BIN_COLORS = np.array(
    [
        [49, 54, 149],
        [69, 117, 180],
        [116, 173, 209],
        [171, 217, 233],
        [224, 243, 248],
        [254, 224, 144],
        [253, 174, 97],
        [244, 109, 67],
        [215, 48, 39],
        [165, 0, 38],
    ],
    dtype=np.uint8,
)
INLIER_COLOR = (69, 117, 180)
OUTLIER_COLOR = (215, 48, 39)


def flow_error_image(flow, gt_flow, valid, dilate=False):
    """KITTI log-colour error map of flow `(height, width, 2)` against `gt_flow`.

    `valid` `(height, width)` marks known ground truth. `dilate=True` also
    paints each valid pixel's colour onto its invalid 3x3 neighbours, as the
    devkit does so that sparse LiDAR ground truth stays visible. Returns
    uint8 RGB `(height, width, 3)`.
    """
    error, magnitude, valid = flow_errors(flow, gt_flow, valid)
    return error_to_color(error, magnitude, valid, dilate)


def disparity_error_image(disparity, gt_disparity, valid, dilate=False):
    """KITTI log-colour error map of a disparity `(height, width)` against `gt_disparity`.

    Arguments and result as `flow_error_image`.
    """
    error, magnitude, valid = disparity_errors(disparity, gt_disparity, valid)
    return error_to_color(error, magnitude, valid, dilate)


def flow_outlier_image(flow, gt_flow, valid, dilate=False):
    """Outlier map of flow `(height, width, 2)`: red outliers, blue inliers, black invalid."""
    error, magnitude, valid = flow_errors(flow, gt_flow, valid)
    return outlier_to_color(is_outlier(error, magnitude), valid, dilate)


def disparity_outlier_image(disparity, gt_disparity, valid, dilate=False):
    """Outlier map of a disparity `(height, width)`: red outliers, blue inliers, black invalid."""
    error, magnitude, valid = disparity_errors(disparity, gt_disparity, valid)
    return outlier_to_color(is_outlier(error, magnitude), valid, dilate)


def error_to_color(error, magnitude, valid, dilate=False):
    """Colour errors `(height, width)` with the devkit's log table (see module docstring)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        # fmin drops the NaN of 0 / 0, so a zero error on zero motion is n = 0.
        normalised = np.fmin(error / OUTLIER_PIXELS, (1.0 / OUTLIER_FRACTION) * error / magnitude)
    bins = np.searchsorted(_LOG_BIN_STARTS, np.where(valid, normalised, 0.0), side="right") - 1
    colors = np.where(valid[..., None], _LOG_BIN_COLORS[bins], 0).astype(np.uint8)
    return _dilate_valid(colors, valid) if dilate else colors


def outlier_to_color(outlier, valid, dilate=False):
    """Red where `outlier`, blue where valid and not, black where not `valid`; `dilate` as above."""
    colors = np.where(outlier[..., None], OUTLIER_COLOR, INLIER_COLOR)
    colors = np.where(valid[..., None], colors, 0).astype(np.uint8)
    return _dilate_valid(colors, valid) if dilate else colors


def flow_errors(flow, gt_flow, valid):
    """End-point error E and gt magnitude M `(height, width)` of flow `(height, width, 2)`.

    Returns `(E, M, valid)`, both maps 0 where not `valid`, and the mask as
    booleans. Raises ValueError on mismatched shapes or on NaN where valid.
    """
    flow = _checks.field(flow, "flow", channels=2)
    gt_flow = _checks.field(gt_flow, "gt_flow", channels=2)
    valid = _checked_pair(flow, gt_flow, valid)
    error = np.linalg.norm(np.where(valid[..., None], flow - gt_flow, 0.0), axis=-1)
    magnitude = np.linalg.norm(np.where(valid[..., None], gt_flow, 0.0), axis=-1)
    return error, magnitude, valid


def disparity_errors(disparity, gt_disparity, valid):
    """Absolute error E and |gt| M `(height, width)` of a disparity; as `flow_errors`."""
    disparity = _checks.field(disparity, "disparity")
    gt_disparity = _checks.field(gt_disparity, "gt_disparity")
    valid = _checked_pair(disparity, gt_disparity, valid)
    error = np.abs(np.where(valid, disparity - gt_disparity, 0.0))
    return error, np.abs(np.where(valid, gt_disparity, 0.0)), valid


def _checked_pair(estimate, ground_truth, valid):
    """Check grids and finiteness where `valid`; return the boolean mask."""
    if estimate.shape != ground_truth.shape:
        raise ValueError(f"estimate has shape {estimate.shape} but ground truth has shape {ground_truth.shape}")
    valid = _checks.mask(valid, "valid", estimate.shape)
    for name, array in (("estimate", estimate), ("ground truth", ground_truth)):
        finite = np.isfinite(array) if array.ndim == 2 else np.all(np.isfinite(array), axis=-1)
        if np.any(valid & ~finite):
            raise ValueError(f"{name} has {int(np.sum(valid & ~finite))} NaN or infinite values at valid pixels")
    return valid


def _dilate_valid(colors, valid):
    """Give each invalid pixel the colour of a valid 3x3 neighbour, if it has one.

    Valid pixels keep their own colour, so dilation never hides an error.
    """
    height, width = valid.shape
    padded_colors = np.pad(colors, ((1, 1), (1, 1), (0, 0)))
    padded_valid = np.pad(valid, 1)
    result = colors.copy()
    filled = valid.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            window = (slice(1 + dy, 1 + dy + height), slice(1 + dx, 1 + dx + width))
            take = padded_valid[window] & ~filled
            result[take] = padded_colors[window][take]
            filled |= take
    return result
