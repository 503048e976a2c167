"""PWOC-3D `.sfl` scene flow files.

The layout is that of Middlebury `.flo` (see `flo.py`) with 4 channels: a
"PIEH" tag (float32 202021.25), int32 width, int32 height, then
width * height * 4 little-endian float32 in row order, interleaved u, v, d0, d1
(pixels). Arrays are `(height, width, 4)` float32.

Unknown values are marked in the data itself: flow is unknown where |u| or |v|
exceeds 1e9, a disparity is unknown where it is <= 0.
"""

import numpy as np

from pwoc3d_keras.constants import UNKNOWN_FLOW_THRESHOLD
from pwoc3d_keras.io.flo import read_tagged, write_tagged


def read_sfl(path):
    """Read an `.sfl` file: float32 `(height, width, 4)` u, v, d0, d1 in pixels."""
    return read_tagged(path, 4)


def write_sfl(path, scene_flow):
    """Write float `(height, width, 4)` u, v, d0, d1 as an `.sfl` file, atomically."""
    write_tagged(path, scene_flow, 4)


def sfl_valid(scene_flow):
    """Validity of each channel of a `(height, width, 4)` scene flow, by the `.sfl` rules.

    Returns float32 `(height, width, 4)`, 1 where known: u and v share one
    validity, |u| <= 1e9 and |v| <= 1e9; d0 and d1 each where > 0. Non-finite
    values count as unknown as well, since no ground truth is NaN or infinite.
    """
    scene_flow = np.asarray(scene_flow)
    if scene_flow.ndim != 3 or scene_flow.shape[2] != 4:
        raise ValueError(f"expected scene flow of shape (height, width, 4), got {scene_flow.shape}")
    finite = np.isfinite(scene_flow)
    flow = np.all(finite[..., :2] & (np.abs(scene_flow[..., :2]) <= UNKNOWN_FLOW_THRESHOLD), axis=-1)
    disparity = finite[..., 2:] & (scene_flow[..., 2:] > 0)
    return np.concatenate([flow[..., None], flow[..., None], disparity], axis=-1).astype(np.float32)
