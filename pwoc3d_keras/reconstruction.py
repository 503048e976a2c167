"""3D geometry of a rectified stereo rig: scene flow to 3D points and motion.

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
The camera comes from `io.kitti_calibration`; `io.ply` writes the points.
"""

from typing import NamedTuple

import numpy as np

from pwoc3d_keras.constants import UNKNOWN_FLOW_THRESHOLD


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
