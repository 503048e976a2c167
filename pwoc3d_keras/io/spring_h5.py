"""Spring benchmark ground truth: HDF5 files `.dsp5` (disparity) and `.flo5` (optical flow).

`.dsp5` holds dataset "disparity", float32 `(height, width)`; `.flo5` holds
dataset "flow", float32 `(height, width, 2)` u, v. Spring stores its ground
truth at twice the image resolution in each direction; these functions read
and write what is stored, without resampling. NaN marks unknown values and is
returned as is.

h5py is an optional dependency (`pip install "pwoc3d-keras[spring]"`), imported
only when a Spring file is touched.
"""

import errno
import os

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_path

DISPARITY_KEY = "disparity"
FLOW_KEY = "flow"


def _h5py():
    """Import h5py, or say which extra provides it."""
    try:
        import h5py
    except ImportError as error:
        raise ImportError('Spring .dsp5 / .flo5 files need h5py: pip install "pwoc3d-keras[spring]"') from error
    return h5py


def _read(path, key, channels):
    """Read dataset `key` of HDF5 file `path` as float32 of the shape `channels` implies."""
    h5py = _h5py()
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, "no such Spring file", path)
    if not h5py.is_hdf5(path):
        raise FormatError(f"{path}: not an HDF5 file")
    with h5py.File(path, "r") as f:
        if key not in f:
            raise FormatError(f"{path}: missing dataset {key!r} (found {sorted(f.keys())})")
        data = np.asarray(f[key][()])
    if not _shape_ok(data.shape, channels):
        raise FormatError(f"{path}: dataset {key!r} has shape {data.shape}, expected {_shape_text(channels)}")
    return data.astype(np.float32)


def _write(path, key, array, channels):
    """Write `array` as gzip-compressed float32 dataset `key` of a new HDF5 file, atomically."""
    array = np.asarray(array)
    if not _shape_ok(array.shape, channels):
        raise FormatError(f"{path}: expected {_shape_text(channels)}, got shape {array.shape}")
    if not np.issubdtype(array.dtype, np.floating):
        raise FormatError(f"{path}: expected a floating-point array, got dtype {array.dtype}")
    h5py = _h5py()
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.create_dataset(key, data=array.astype(np.float32), compression="gzip")


def _shape_ok(shape, channels):
    """Whether `shape` is non-empty (height, width), or (height, width, channels) when channels is set."""
    if channels is None:
        return len(shape) == 2 and 0 not in shape
    return len(shape) == 3 and shape[2] == channels and 0 not in shape


def _shape_text(channels):
    """The expected shape, for error messages."""
    return "(height, width)" if channels is None else f"(height, width, {channels})"


def read_spring_disparity(path):
    """Read a Spring `.dsp5` file: float32 `(height, width)`, NaN where unknown."""
    return _read(path, DISPARITY_KEY, None)


def read_spring_flow(path):
    """Read a Spring `.flo5` file: float32 `(height, width, 2)` u, v, NaN where unknown."""
    return _read(path, FLOW_KEY, 2)


def write_spring_disparity(path, disparity):
    """Write float `(height, width)` disparity as a gzip-compressed Spring `.dsp5` file, atomically."""
    _write(path, DISPARITY_KEY, disparity, None)


def write_spring_flow(path, flow):
    """Write float `(height, width, 2)` flow as a gzip-compressed Spring `.flo5` file, atomically."""
    _write(path, FLOW_KEY, flow, 2)
