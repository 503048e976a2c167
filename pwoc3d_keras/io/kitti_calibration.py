"""KITTI's camera calibration file `calib_cam_to_cam.txt`: the rectified stereo camera."""

import re

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.reconstruction import StereoCalibration


def read_kitti_calibration(path):
    """Read the rectified left-colour camera and baseline from KITTI's `calib_cam_to_cam.txt`.

    The file holds lines `KEY: v1 v2 ...`; `P_rect_02` and `P_rect_03` are
    the 3x4 row-major projections of the rectified left (2) and right (3)
    colour cameras, P = K [I | t] with K = [[f, 0, c_x], [0, f, c_y], [0, 0, 1]]
    and P[0, 3] = -f * (x position of the camera), hence

        B = (P2[0, 3] - P3[0, 3]) / f.

    Returns `StereoCalibration(focal, principal_point=(c_x, c_y), baseline)`
    (pixels, pixels, metres); rectified KITTI cameras share f in x and y.
    Raises `FormatError` naming `path` and the key on a missing or malformed
    entry, or a non-positive focal length or baseline.
    """
    entries = _read_calibration_entries(path)
    left = _projection(entries, "P_rect_02", path)
    right = _projection(entries, "P_rect_03", path)
    focal = left[0, 0]
    if not focal > 0:
        raise FormatError(f"{path}: P_rect_02 has focal length {focal}, expected > 0")
    baseline = (left[0, 3] - right[0, 3]) / focal
    if not baseline > 0:
        raise FormatError(f"{path}: P_rect_02 / P_rect_03 give baseline {baseline}, expected > 0")
    return StereoCalibration(float(focal), (float(left[0, 2]), float(left[1, 2])), float(baseline))


def _read_calibration_entries(path):
    """Map each `KEY:` of a KITTI calibration file to the rest of its line."""
    with open(path, encoding="ascii") as f:
        lines = f.read().splitlines()
    entries = {}
    for line in lines:
        match = re.match(r"^\s*([^:\s]+)\s*:(.*)$", line)
        if match:
            entries[match.group(1)] = match.group(2)
    return entries


def _projection(entries, key, path):
    """The 3x4 matrix of entry `key`, or FormatError naming `path` and `key`."""
    if key not in entries:
        raise FormatError(f"{path}: no entry {key}")
    try:
        values = np.array([float(token) for token in entries[key].split()])
    except ValueError as error:
        raise FormatError(f"{path}: {key} is not a list of numbers: {error}") from None
    if values.size != 12 or not np.all(np.isfinite(values)):
        raise FormatError(f"{path}: {key} must hold 12 finite numbers, got {values.size}: {entries[key].strip()}")
    return values.reshape(3, 4)
