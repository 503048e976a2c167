"""Write tiny dataset files by hand, independently of `pwoc3d_keras.io`.

Each writer encodes the published format directly (OpenCV for PNG, raw bytes
for PFM, h5py for Spring), so that the dataset tests also check the package's
readers against the formats rather than against their own writers.
"""

import pathlib

import cv2
import h5py
import numpy as np


def write_rgb_png(path, image):
    """Write float (height, width, 3) RGB in [0, 1] as an 8-bit PNG; return what it stores."""
    stored = np.round(np.asarray(image) * 255).astype(np.uint8)
    _make_parent(path)
    cv2.imwrite(str(path), stored[..., ::-1])
    return stored.astype(np.float32) / 255


def write_kitti_disparity_png(path, disparity):
    """Write (height, width) pixels as KITTI's uint16 PNG: d * 256, 0 = unknown."""
    _make_parent(path)
    cv2.imwrite(str(path), np.round(np.asarray(disparity) * 256).astype(np.uint16))


def write_kitti_flow_png(path, flow, valid):
    """Write (height, width, 2) pixels as KITTI's 16-bit RGB PNG: u, v at 64 * f + 2^15, valid flag."""
    raw = np.round(np.asarray(flow) * 64 + 2**15).astype(np.uint16)
    flag = np.asarray(valid).astype(np.uint16)
    _make_parent(path)
    # OpenCV stores the channels BGR, so the file's R = u, G = v, B = valid.
    cv2.imwrite(str(path), np.stack([flag, raw[..., 1], raw[..., 0]], axis=-1))


def write_gray_png(path, labels):
    """Write (height, width) uint8 labels as a single-channel PNG."""
    _make_parent(path)
    cv2.imwrite(str(path), np.asarray(labels, dtype=np.uint8))


def write_pfm_bytes(path, array):
    """Write (height, width) or (height, width, 3) float32 as little-endian PFM (rows bottom-up)."""
    array = np.asarray(array, dtype="<f4")
    tag = b"PF" if array.ndim == 3 else b"Pf"
    height, width = array.shape[:2]
    _make_parent(path)
    pathlib.Path(path).write_bytes(tag + f"\n{width} {height}\n-1.0\n".encode() + array[::-1].tobytes())


def write_spring_h5(path, key, array):
    """Write one Spring HDF5 file: dataset `key` ("disparity" or "flow") holding `array`."""
    _make_parent(path)
    with h5py.File(path, "w") as f:
        f.create_dataset(key, data=np.asarray(array, dtype=np.float32))


def _make_parent(path):
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
