"""Exact scene flow and visibility of every pixel, from the scene geometry.

The point seen at a pixel keeps its surface and material coordinates (p, q)
from t to t+1, so its position at the other time is known exactly; projecting
it gives the flow and the disparities without any image matching.
"""

import numpy as np

from pwoc3d_keras.contract import OCCLUSION_VIEWS
from pwoc3d_keras.data.synthetic.render import cast_rays
from pwoc3d_keras.data.synthetic.scene import time_of

# Relative depth difference under which a re-cast ray is taken to hit the same
# point; two hits of the same plane along one ray agree to round-off.
_DEPTH_TOLERANCE = 1e-6


def camera_points(scene, hits, view):
    """Camera coordinates x, y, z, each (N,), in `view` at its time of the hit points.

    A hit (surface s, p, q) is the point o_s + p a1_s + q a2_s of the
    surface's frame at that time, taken into the camera by its pose.
    """
    pose = scene.pose(view)
    frames = [surface.frame(time_of(view)) for surface in scene.surfaces]
    origins = pose.apply(np.stack([origin for origin, _ in frames]))
    axes = pose.rotate(np.stack([axes for _, axes in frames]))
    index = hits.surface
    return tuple(
        origins[:, k][index] + hits.p * axes[:, 0, k][index] + hits.q * axes[:, 1, k][index] for k in range(3)
    )


def project_into(scene, hits, view):
    """Pixel x, y and depth Z, each (N,), of the hit points in `view` at that view's time."""
    x, y, z = camera_points(scene, hits, view)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (*scene.camera.project(x, y, z), z)


def scene_flow(scene, hits, target):
    """Ground truth (height, width, 4) float32 of the pixels of a left view, from its pixel `hits`.

    u, v = projection in the left view `target` minus the pixel; d0 = f B / Z
    at the pixel; d1 = f B / Z' in `target` of the same point, in the source's grid.
    """
    camera = scene.camera
    x, y = camera.pixel_grid()
    x_target, y_target, depth_target = project_into(scene, hits, target)
    flow = np.stack(
        [
            x_target - x.ravel(),
            y_target - y.ravel(),
            camera.disparity(hits.depth),
            camera.disparity(depth_target),
        ],
        axis=-1,
    )
    return flow.reshape(camera.height, camera.width, 4).astype(np.float32)


def visibility(scene, hits, view):
    """1 where the point hit by each ray of `hits` is visible in `view`, else 0; (N,) float32.

    Visible means: in front of the camera, projecting onto the image, and the
    ray of `view` through the projection hits the same surface at the same
    depth (otherwise something nearer occludes it).
    """
    x, y, depth = project_into(scene, hits, view)
    ahead = depth > 0
    x, y = np.where(ahead, x, 0.0), np.where(ahead, y, 0.0)
    seen = cast_rays(scene, view, x, y)
    same = (seen.surface == hits.surface) & (np.abs(seen.depth - depth) <= _DEPTH_TOLERANCE * depth)
    return (ahead & scene.camera.contains(x, y) & same).astype(np.float32)


def occlusion(scene, hits, views=OCCLUSION_VIEWS):
    """Visibility masks (height, width, len(views)) of the pixels of left t (`hits`) in `views`."""
    camera = scene.camera
    masks = np.stack([visibility(scene, hits, view) for view in views], axis=-1)
    return masks.reshape(camera.height, camera.width, len(views))


def object_map(scene, hits):
    """1 where a pixel sees an object, 0 where it sees the background (surface 0); (height, width)."""
    camera = scene.camera
    return (hits.surface > 0).astype(np.float32).reshape(camera.height, camera.width)
