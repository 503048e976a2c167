"""Ground truth that marks unknown values as NaN or infinity (FlyingThings3D, Spring)."""

import numpy as np


def finite_scene_flow(values):
    """Split (height, width, 4) u, v, d0, d1 into values and validity.

    A channel is valid where it is finite; u and v share validity (a flow
    vector is known only as a whole). Unknown values become 0.

    Returns:
        (scene_flow, valid), both float32 (height, width, 4).
    """
    valid = np.isfinite(values)
    valid[..., :2] = np.all(valid[..., :2], axis=-1, keepdims=True)
    return np.where(valid, values, 0).astype(np.float32), valid.astype(np.float32)
