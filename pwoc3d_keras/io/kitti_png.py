"""KITTI 2015 16-bit PNG disparity and optical flow maps (the devkit's encoding).

Disparity: one uint16 channel; disparity = value / 256, value 0 = invalid.

Flow: three uint16 channels in file order R, G, B:
    u = (R - 2**15) / 64,  v = (G - 2**15) / 64,  valid = B > 0.
OpenCV hands the channels over as B, G, R, so they are reversed here.

As in the devkit, invalid flow pixels are written as 0 in all three channels
and read back as u = v = 0. Arrays are float32 `(height, width)` (disparity),
`(height, width, 2)` (flow) and bool `(height, width)` (validity).
"""

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.images import read_unchanged, write_encoded

DISPARITY_SCALE = 256.0
FLOW_SCALE = 64.0
FLOW_OFFSET = 2.0**15
# |flow| below this encodes without clipping: (65535 - 2**15) / 64 ~ 511.98.
FLOW_LIMIT = 512.0


def _read_uint16(path, channels):
    """Decode `path`, insisting on uint16 with `channels` channels (OpenCV order)."""
    image = read_unchanged(path)
    shape_ok = image.ndim == 2 if channels == 1 else image.ndim == 3 and image.shape[2] == channels
    if image.dtype != np.uint16 or not shape_ok:
        raise FormatError(
            f"{path}: expected a 16-bit PNG with {channels} channel(s), got dtype {image.dtype} shape {image.shape}"
        )
    return image


def _mask(path, valid, shape, default):
    """`valid` as bool of `shape`, or `default` when it is None."""
    if valid is None:
        return default
    valid = np.asarray(valid)
    if valid.shape != shape:
        raise FormatError(f"{path}: valid mask of shape {valid.shape} does not match the map's {shape}")
    return valid.astype(bool)


def _float_array(path, array, shape_text, ok):
    """`array` as float64 after checking that `ok(shape)` holds and the dtype is floating."""
    array = np.asarray(array)
    if not ok(array.shape) or 0 in array.shape:
        raise FormatError(f"{path}: expected {shape_text}, got shape {array.shape}")
    if not np.issubdtype(array.dtype, np.floating):
        raise FormatError(f"{path}: expected a floating-point array, got dtype {array.dtype}")
    return array.astype(np.float64)


def read_kitti_disparity(path):
    """Read a KITTI disparity PNG: (disparity float32 `(height, width)`, valid bool `(height, width)`)."""
    value = _read_uint16(path, 1)
    return (value / DISPARITY_SCALE).astype(np.float32), value > 0


def write_kitti_disparity(path, disparity, valid=None):
    """Write float `(height, width)` disparity as a KITTI disparity PNG, atomically.

    Pixels that are valid and > 0 store clip(round(d * 256), 1, 65535), the
    lower bound keeping a tiny disparity from reading back as invalid; all
    others store 0. `valid` defaults to `disparity > 0`.
    """
    disparity = _float_array(path, disparity, "(height, width)", lambda shape: len(shape) == 2)
    positive = disparity > 0
    keep = _mask(path, valid, disparity.shape, positive) & positive
    value = np.clip(np.rint(np.where(keep, disparity, 0.0) * DISPARITY_SCALE), 1, 65535)
    write_encoded(path, np.where(keep, value, 0).astype(np.uint16), ".png")


def read_kitti_flow(path):
    """Read a KITTI flow PNG: (flow float32 `(height, width, 2)` u, v, valid bool `(height, width)`)."""
    rgb = _read_uint16(path, 3)[..., ::-1]
    valid = rgb[..., 2] > 0
    flow = (rgb[..., :2] - FLOW_OFFSET) / FLOW_SCALE
    return np.where(valid[..., None], flow, 0.0).astype(np.float32), valid


def write_kitti_flow(path, flow, valid=None):
    """Write float `(height, width, 2)` flow as a KITTI flow PNG, atomically.

    Valid pixels store clip(round(f * 64 + 2**15), 0, 65535) for u and v and 1
    in the validity channel; others store 0 everywhere. `valid` defaults to
    finite u, v with |u|, |v| < 512; non-finite flow is never written as valid.
    """
    flow = _float_array(path, flow, "(height, width, 2)", lambda shape: len(shape) == 3 and shape[2] == 2)
    finite = np.all(np.isfinite(flow), axis=-1)
    # NaN and inf fail the comparison, so the default mask is finite too.
    in_range = np.all(np.abs(flow) < FLOW_LIMIT, axis=-1)
    keep = _mask(path, valid, flow.shape[:2], in_range) & finite
    value = np.clip(np.rint(np.where(keep[..., None], flow, 0.0) * FLOW_SCALE + FLOW_OFFSET), 0, 65535)
    rgb = np.concatenate([value, np.ones_like(value[..., :1])], axis=-1) * keep[..., None]
    write_encoded(path, rgb[..., ::-1].astype(np.uint16), ".png")
