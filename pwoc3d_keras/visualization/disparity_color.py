"""Disparity as colour: the KITTI devkit's false-colour map, or an OpenCV colour map.

The KITTI map (`disp_to_color` of the stereo / scene flow devkit) is piecewise
linear through eight RGB nodes

    black, blue, red, magenta, green, cyan, yellow, white

with segment lengths proportional to 114, 185, 114, 174, 114, 185, 114 (of
1000). A disparity d is normalised to t = clip(d / max_disparity, 0, 1); in
the segment [c_i, c_{i+1}) holding t the colour is

    rgb = (1 - w) * node_i + w * node_{i+1},   w = (t - c_i) / (c_{i+1} - c_i)

and the byte is floor(255 * rgb), so 0 is black and max_disparity white.
"""

import cv2
import numpy as np

from pwoc3d_keras.visualization import _checks

KITTI_COLORMAP = "kitti"

_KITTI_NODES = np.array(
    [[0, 0, 0], [0, 0, 1], [1, 0, 0], [1, 0, 1], [0, 1, 0], [0, 1, 1], [1, 1, 0], [1, 1, 1]],
    dtype=np.float64,
)
_KITTI_SEGMENTS = np.array([114, 185, 114, 174, 114, 185, 114], dtype=np.float64)


def known_disparity(disparity):
    """Boolean map: finite disparity > 0 (0 and negatives mean "unknown")."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(disparity) & (disparity > 0)


def disparity_to_color(disparity, max_disparity=None, colormap=KITTI_COLORMAP):
    """Colour-code a disparity map `(height, width)` in pixels.

    `max_disparity` (> 0) maps to the top of the colour map; by default the
    largest known disparity. `colormap` is `"kitti"` (the devkit's map) or
    an OpenCV colour-map id such as `cv2.COLORMAP_MAGMA`. Unknown pixels
    (<= 0 or NaN) are black. Returns uint8 RGB `(height, width, 3)`.
    """
    disparity = _checks.field(disparity, "disparity")
    max_disparity = _checks.positive_scale(max_disparity, "max_disparity")
    known = known_disparity(disparity)
    if max_disparity is None:
        max_disparity = _largest_known(disparity, known)
    scaled = np.clip(np.where(known, disparity, 0.0) / max_disparity, 0.0, 1.0)
    rgb = _kitti_colors(scaled) if colormap == KITTI_COLORMAP else _opencv_colors(scaled, colormap)
    return np.where(known[..., None], rgb, 0).astype(np.uint8)


def disparity_pair_to_color(d0, d1, max_disparity=None, colormap=KITTI_COLORMAP):
    """Colour-code d0 and d1 `(height, width)` on one shared scale.

    A shared scale (by default the largest known value of either map) keeps
    equal disparities equal in colour, so the change from t to t+1 reads
    directly off the pair. Returns two uint8 RGB `(height, width, 3)`.
    """
    d0 = _checks.field(d0, "d0")
    d1 = _checks.field(d1, "d1")
    _checks.same_grid("d0", d0.shape, "d1", d1.shape)
    if max_disparity is None:
        both = np.concatenate([d0, d1], axis=1)
        max_disparity = _largest_known(both, known_disparity(both))
    return (
        disparity_to_color(d0, max_disparity, colormap),
        disparity_to_color(d1, max_disparity, colormap),
    )


def _largest_known(disparity, known):
    """Largest known disparity; 1 when none is known, so the scale stays defined."""
    return float(disparity[known].max()) if known.any() else 1.0


def _kitti_colors(scaled):
    """KITTI devkit colours of `scaled` in [0, 1]; float RGB bytes `(..., 3)`."""
    bounds = np.concatenate([[0.0], np.cumsum(_KITTI_SEGMENTS)]) / _KITTI_SEGMENTS.sum()
    # t == 1 belongs to the last segment (ending in white), not past it.
    segment = np.clip(np.searchsorted(bounds, scaled, side="right") - 1, 0, len(_KITTI_SEGMENTS) - 1)
    weight = ((scaled - bounds[segment]) / (bounds[segment + 1] - bounds[segment]))[..., None]
    color = (1 - weight) * _KITTI_NODES[segment] + weight * _KITTI_NODES[segment + 1]
    return np.floor(255 * np.clip(color, 0.0, 1.0))


def _opencv_colors(scaled, colormap):
    """OpenCV colour map `colormap` of `scaled` in [0, 1]; RGB bytes `(..., 3)`."""
    if not isinstance(colormap, (int, np.integer)) or isinstance(colormap, bool):
        raise ValueError(f"colormap must be 'kitti' or an OpenCV colour-map id, got {colormap!r}")
    grey = np.round(255 * scaled).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(grey, int(colormap)), cv2.COLOR_BGR2RGB)
