"""Middlebury `.flo` optical flow, and the "PIEH"-tagged layout it shares with `.sfl`.

Layout, little-endian throughout:

    4 bytes   tag "PIEH" (the same bytes as the float32 202021.25)
    int32     width
    int32     height
    float32   width * height * channels values, row-major, channels interleaved

`.flo` has 2 channels (u, v); `.sfl` (see `sfl.py`) has 4 (u, v, d0, d1).
Arrays are `(height, width, channels)` float32.
"""

import os
import struct

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open

TAG = b"PIEH"
_HEADER = struct.Struct("<4sii")
# The "PIEH" files of this package, by channel count: same header, different data lengths.
_KINDS = {2: ".flo (u, v)", 4: ".sfl (u, v, d0, d1)"}


def read_tagged(path, channels):
    """Read a "PIEH"-tagged file of `channels` interleaved float32 channels.

    Returns float32 `(height, width, channels)`. Raises `FormatError` naming
    `path` on a bad tag, a non-positive size, or a data length other than
    `width * height * channels * 4` bytes.
    """
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < _HEADER.size:
        raise FormatError(f"{path}: truncated header: expected {_HEADER.size} bytes, got {len(raw)}")
    tag, width, height = _HEADER.unpack_from(raw)
    if tag != TAG:
        raise FormatError(f"{path}: bad magic {tag!r}, expected {TAG!r}")
    if width <= 0 or height <= 0:
        raise FormatError(f"{path}: bad size width={width} height={height}")
    expected = width * height * channels * 4
    got = len(raw) - _HEADER.size
    other = got // (width * height * 4)
    if got != expected and got == width * height * other * 4 and other in _KINDS and channels in _KINDS:
        raise FormatError(f"{path}: holds {other} channels, a {_KINDS[other]}, not a {_KINDS[channels]}")
    if got != expected:
        kind = "truncated" if got < expected else "trailing bytes"
        raise FormatError(
            f"{path}: {kind}: expected {expected} data bytes for {width}x{height}x{channels} float32, got {got}"
        )
    data = np.frombuffer(raw, dtype="<f4", offset=_HEADER.size)
    return data.reshape(height, width, channels).astype(np.float32)


def write_tagged(path, array, channels):
    """Write float `(height, width, channels)` `array` as a "PIEH"-tagged file, atomically.

    Raises `FormatError` naming `path` and the offending shape or dtype.
    """
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[2] != channels or 0 in array.shape:
        raise FormatError(f"{path}: expected an array of shape (height, width, {channels}), got {array.shape}")
    if not np.issubdtype(array.dtype, np.floating):
        raise FormatError(f"{path}: expected a floating-point array, got dtype {array.dtype}")
    height, width = array.shape[:2]
    with atomic_open(os.fspath(path), "wb") as f:
        f.write(_HEADER.pack(TAG, width, height))
        f.write(np.ascontiguousarray(array, dtype="<f4").tobytes())


def read_flo(path):
    """Read a Middlebury `.flo` file: float32 `(height, width, 2)` holding u, v in pixels."""
    return read_tagged(path, 2)


def write_flo(path, flow):
    """Write float `(height, width, 2)` flow (u, v in pixels) as a Middlebury `.flo` file."""
    write_tagged(path, flow, 2)
