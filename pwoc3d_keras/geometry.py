"""3D geometry of a rectified stereo rig: scene flow to 3D points and motion, KITTI calibration, PLY.

Camera model: rectified stereo pair, pinhole, no distortion; the right camera
is the left one shifted by the baseline B along +x. Coordinates are in the
left camera's frame: x right, y down, z forward (optical axis), origin at the
optical centre. Focal lengths f (x) and f_y (y) and the principal point
(c_x, c_y) are in pixels, B in metres, so points come out in metres. Pixel
(x, y) is column x, row y, its centre at integer coordinates (KITTI's
convention for the principal point).

A pixel (x, y) with disparity d > 0 back-projects to

    Z = f * B / d,   X = (x - c_x) * Z / f,   Y = (y - c_y) * Z / f_y.

Scene flow (u, v, d0, d1) in left t's grid gives the same scene point at t
from (x, y, d0) and at t+1 from (x + u, y + v, d1), both in the left camera
frame of their own time, so the motion includes the camera's ego-motion.
"""

import re
from typing import NamedTuple

import numpy as np

from pwoc3d_keras.constants import UNKNOWN_FLOW_THRESHOLD
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open


class StereoCalibration(NamedTuple):
    """Rectified stereo camera: focal length and principal point (c_x, c_y) in pixels, baseline in metres."""

    focal: float
    principal_point: tuple
    baseline: float


def scene_flow_to_3d(scene_flow, focal, baseline, principal_point, focal_y=None):
    """3D points at t and t+1 and their motion from scene flow `(height, width, 4)`.

    `focal`, `focal_y` (default `focal`) and `principal_point` (c_x, c_y)
    in pixels, `baseline` in metres, all finite and (focal lengths and
    baseline) > 0. Returns a dict of float64 arrays:

    - `points_t0` `(height, width, 3)`: (X, Y, Z) from (x, y, d0);
    - `points_t1` `(height, width, 3)`: from (x + u, y + v, d1);
    - `motion` `(height, width, 3)`: `points_t1 - points_t0`;
    - `valid` `(height, width)` bool: d0 > 0, d1 > 0, all four channels
      finite and |u|, |v| <= 1e9. The three point arrays are NaN elsewhere.
    """
    scene_flow = _scene_flow(scene_flow)
    focal = _positive(focal, "focal")
    focal_y = focal if focal_y is None else _positive(focal_y, "focal_y")
    baseline = _positive(baseline, "baseline")
    cx, cy = _principal_point(principal_point)
    valid = _valid(scene_flow)
    flow_u, flow_v, d0, d1 = np.where(valid[..., None], scene_flow, np.nan).transpose(2, 0, 1)
    y, x = np.mgrid[: scene_flow.shape[0], : scene_flow.shape[1]].astype(np.float64)
    points_t0 = _back_project(x, y, d0, focal, focal_y, baseline, cx, cy)
    points_t1 = _back_project(x + flow_u, y + flow_v, d1, focal, focal_y, baseline, cx, cy)
    return {"points_t0": points_t0, "points_t1": points_t1, "motion": points_t1 - points_t0, "valid": valid}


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


def write_ply(path, points, colors=None, motion=None, valid=None):
    """Write 3D points as a binary little-endian PLY point cloud, atomically.

    `points` `(..., 3)` in metres, e.g. `(height, width, 3)`; optional
    `colors` `(..., 3)` RGB, uint8 or float in [0, 1] (stored as
    round(255 * c)); optional `motion` `(..., 3)` stored as float properties
    `vx vy vz`; optional `valid` `(...)` selecting the points to write
    (default: those whose point and motion are finite). Vertex properties:
    `float x y z`, then `uchar red green blue`, then `float vx vy vz`.
    Returns the number of vertices written. Raises ValueError on mismatched
    shapes or on a non-finite point or motion that `valid` selects.
    """
    points = _vectors(points, "points")
    arrays = {"points": points}
    if colors is not None:
        arrays["colors"] = _colors(colors, points.shape)
    if motion is not None:
        arrays["motion"] = _vectors(motion, "motion", points.shape)
    keep = _kept_vertices(points, arrays.get("motion"), valid)
    vertices = _vertex_records(arrays, keep)
    with atomic_open(path, "wb") as f:
        f.write(_ply_header(vertices.dtype, len(vertices)))
        f.write(vertices.tobytes())
    return len(vertices)


def _back_project(x, y, disparity, focal, focal_y, baseline, cx, cy):
    """(X, Y, Z) `(height, width, 3)` of pixels (x, y) at `disparity` (see module docstring)."""
    depth = focal * baseline / disparity
    return np.stack([(x - cx) * depth / focal, (y - cy) * depth / focal_y, depth], axis=-1)


def _scene_flow(scene_flow):
    scene_flow = np.asarray(scene_flow, dtype=np.float64)
    if scene_flow.ndim != 3 or scene_flow.shape[2] != 4 or 0 in scene_flow.shape:
        raise ValueError(f"scene_flow: expected shape (height, width, 4), got {scene_flow.shape}")
    return scene_flow


def _valid(scene_flow):
    """Pixels whose four channels are known (see `scene_flow_to_3d`)."""
    with np.errstate(invalid="ignore"):
        finite = np.all(np.isfinite(scene_flow), axis=-1)
        flow_known = np.all(np.abs(scene_flow[..., :2]) <= UNKNOWN_FLOW_THRESHOLD, axis=-1)
        disparity_known = np.all(scene_flow[..., 2:] > 0, axis=-1)
    return finite & flow_known & disparity_known


def _positive(value, name):
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite value > 0, got {value}")
    return value


def _principal_point(principal_point):
    point = np.asarray(principal_point, dtype=np.float64)
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise ValueError(f"principal_point must be two finite values (c_x, c_y), got {principal_point!r}")
    return float(point[0]), float(point[1])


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


def _vectors(array, name, shape=None):
    """`array` as float64 `(..., 3)`, matching `shape` if given."""
    array = np.asarray(array, dtype=np.float64)
    if array.ndim < 1 or array.shape[-1] != 3 or (shape is not None and array.shape != shape):
        expected = "(..., 3)" if shape is None else str(shape)
        raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    return array


def _colors(colors, shape):
    """Colours as uint8 `shape` `(..., 3)`; floats must lie in [0, 1]."""
    colors = np.asarray(colors)
    if colors.shape != shape:
        raise ValueError(f"colors: expected shape {shape}, got {colors.shape}")
    if colors.dtype == np.uint8:
        return colors
    colors = colors.astype(np.float64)
    if not np.all(np.isfinite(colors)) or colors.min(initial=0) < 0 or colors.max(initial=0) > 1:
        raise ValueError("colors: float colours must lie in [0, 1] without NaN")
    return np.round(255 * colors).astype(np.uint8)


def _kept_vertices(points, motion, valid):
    """Flat boolean mask of the vertices to write."""
    finite = np.all(np.isfinite(points), axis=-1)
    if motion is not None:
        finite &= np.all(np.isfinite(motion), axis=-1)
    if valid is None:
        return finite.reshape(-1)
    valid = np.asarray(valid)
    if valid.shape != points.shape[:-1]:
        raise ValueError(f"valid: expected shape {points.shape[:-1]}, got {valid.shape}")
    valid = valid.astype(bool)
    if np.any(valid & ~finite):
        raise ValueError(f"{int(np.sum(valid & ~finite))} points marked valid have a NaN or infinite value")
    return valid.reshape(-1)


def _vertex_records(arrays, keep):
    """Packed structured records, one per kept vertex, in PLY property order."""
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    columns = {"points": ("x", "y", "z")}
    if "colors" in arrays:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        columns["colors"] = ("red", "green", "blue")
    if "motion" in arrays:
        fields += [("vx", "<f4"), ("vy", "<f4"), ("vz", "<f4")]
        columns["motion"] = ("vx", "vy", "vz")
    records = np.empty(int(keep.sum()), dtype=np.dtype(fields))
    for key, names in columns.items():
        flat = arrays[key].reshape(-1, 3)[keep]
        for i, name in enumerate(names):
            records[name] = flat[:, i]
    return records


def _ply_header(dtype, count):
    """ASCII PLY header declaring `count` vertices with the fields of `dtype`."""
    ply_types = {np.dtype("<f4"): "float", np.dtype("u1"): "uchar"}
    lines = ["ply", "format binary_little_endian 1.0", "comment written by pwoc3d_keras", f"element vertex {count}"]
    lines += [f"property {ply_types[dtype.fields[name][0]]} {name}" for name in dtype.names]
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")
