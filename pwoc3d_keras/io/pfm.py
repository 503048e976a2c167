"""Portable float maps (`.pfm`), the format of FlyingThings3D's disparity and flow.

Layout: an ASCII header of four whitespace-separated fields,

    "PF" (3 channels) or "Pf" (1 channel), width, height, scale

followed by exactly one whitespace byte, then width * height * channels
float32 values with the rows stored BOTTOM-UP. The sign of the scale gives the
byte order: negative = little-endian, positive = big-endian.

The absolute value of the scale is not applied to the data: by convention it is
a unit hint, not a multiplier, and FlyingThings3D writes 1 anyway.

Arrays are returned top-down: float32 `(height, width)` for "Pf" and
`(height, width, 3)` for "PF".
"""

import os
import re

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open

# A single whitespace byte ends the header: a greedy `\s+` would swallow data
# bytes that happen to be 0x09-0x0d or 0x20.
_HEADER = re.compile(rb"(PF|Pf)\s+(\d+)\s+(\d+)\s+(\S+)\s")
_CHANNELS = {b"PF": 3, b"Pf": 1}


def read_pfm(path):
    """Read a `.pfm` file; rows top-down, float32 `(height, width)` or `(height, width, 3)`.

    Raises `FormatError` naming `path` on a bad header or a data length other
    than width * height * channels * 4 bytes.
    """
    with open(path, "rb") as f:
        raw = f.read()
    match = _HEADER.match(raw)
    if match is None:
        raise FormatError(f"{path}: bad PFM header {raw[:32]!r}, expected 'PF' or 'Pf', width, height, scale")
    magic, width, height, scale_text = match.groups()
    width, height = int(width), int(height)
    try:
        scale = float(scale_text)
    except ValueError:
        raise FormatError(f"{path}: bad PFM scale {scale_text!r}") from None
    if width == 0 or height == 0 or scale == 0 or not np.isfinite(scale):
        raise FormatError(f"{path}: bad PFM header: width={width} height={height} scale={scale}")
    channels = _CHANNELS[magic]
    expected = width * height * channels * 4
    got = len(raw) - match.end()
    if got != expected:
        kind = "truncated" if got < expected else "trailing bytes"
        raise FormatError(
            f"{path}: {kind}: expected {expected} data bytes for {width}x{height}x{channels} float32, got {got}"
        )
    dtype = "<f4" if scale < 0 else ">f4"
    data = np.frombuffer(raw, dtype=dtype, offset=match.end())
    shape = (height, width) if channels == 1 else (height, width, 3)
    return np.flipud(data.reshape(shape)).astype(np.float32)


def write_pfm(path, array):
    """Write float `(height, width)` ("Pf") or `(height, width, 3)` ("PF") as `.pfm`, atomically.

    Little-endian (scale -1), rows bottom-up. Raises `FormatError` naming
    `path` and the offending shape or dtype.
    """
    array = np.asarray(array)
    if not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] == 3)) or 0 in array.shape:
        raise FormatError(
            f"{path}: expected an array of shape (height, width) or (height, width, 3), got {array.shape}"
        )
    if not np.issubdtype(array.dtype, np.floating):
        raise FormatError(f"{path}: expected a floating-point array, got dtype {array.dtype}")
    magic = b"Pf" if array.ndim == 2 else b"PF"
    height, width = array.shape[:2]
    with atomic_open(os.fspath(path), "wb") as f:
        f.write(magic + b"\n%d %d\n-1\n" % (width, height))
        f.write(np.ascontiguousarray(np.flipud(array), dtype="<f4").tobytes())
