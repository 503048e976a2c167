"""The KITTI 2015 error components and outlier rule, for NumPy arrays and Keras tensors alike.

Every function takes `ops`, the array namespace: `numpy` (the default) or
`keras.ops`, which share the few functions used here. Per pixel, of ground
truth `gt` and a prediction, both (..., 4) u, v, d0, d1 in pixels:

    D1: d0, error |d0_gt - d0|, magnitude |d0_gt|, valid where d0 is known
    D2: d1, error |d1_gt - d1|, magnitude |d1_gt|, valid where d1 is known
    Fl: optical flow, error ||(u, v)_gt - (u, v)||_2, magnitude ||(u, v)_gt||_2,
        valid where u and v are known
    SF: all four, error ||gt - prediction||_2 of the 4-vector, valid where all are

A pixel is an outlier of D1, D2 or Fl where its error is > OUTLIER_PIXELS and
> OUTLIER_FRACTION of the magnitude; of SF where it is an outlier of any of
the three, so SF has no magnitude of its own.
"""

import numpy as np

from pwoc3d_keras.constants import OUTLIER_FRACTION, OUTLIER_PIXELS

# The components whose outliers make an SF outlier.
_SF_PARTS = ("D1", "D2", "Fl")


def is_outlier(error, magnitude, ops=np):
    """Boolean KITTI outlier flags of `error` against the ground truth's `magnitude` (same shapes)."""
    return ops.logical_and(error > OUTLIER_PIXELS, error > OUTLIER_FRACTION * magnitude)


def _norm(x, ops):
    return ops.sqrt(ops.sum(ops.square(x), axis=-1))


def component_errors(gt, valid, prediction, ops=np):
    """Per component of `KITTI_COMPONENTS`: (error, magnitude, validity), each (...,).

    Args:
        gt, prediction: (..., 4) u, v, d0, d1 in pixels, e.g. (batch, height, width, 4).
        valid: (..., 4), > 0 where that channel of `gt` is known.
        ops: `numpy` or `keras.ops`.

    Returns:
        {"D1": (error, magnitude, validity), "D2": ..., "Fl": ..., "SF": (error, None, validity)}:
        errors and magnitudes in `gt`'s dtype, validity boolean.
    """
    error = gt - prediction
    known = valid > 0
    return {
        "D1": (ops.abs(error[..., 2]), ops.abs(gt[..., 2]), known[..., 2]),
        "D2": (ops.abs(error[..., 3]), ops.abs(gt[..., 3]), known[..., 3]),
        "Fl": (_norm(error[..., 0:2], ops), _norm(gt[..., 0:2], ops), ops.logical_and(known[..., 0], known[..., 1])),
        "SF": (_norm(error, ops), None, ops.all(known, axis=-1)),
    }


def outliers(errors, component, ops=np):
    """Boolean outlier flags (...,) of `component`, from the output of `component_errors`."""
    if component == "SF":
        d1, d2, fl = (outliers(errors, part, ops) for part in _SF_PARTS)
        return ops.logical_or(ops.logical_or(d1, d2), fl)
    error, magnitude, _ = errors[component]
    return is_outlier(error, magnitude, ops)
