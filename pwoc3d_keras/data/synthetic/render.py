"""Ray casting of planar surfaces and shading with their textures."""

import dataclasses

import numpy as np

from pwoc3d_keras.data.synthetic.scene import time_of

# Hits closer than this to the camera centre (in scene units) are ignored.
_NEAR = 1e-6


@dataclasses.dataclass(frozen=True)
class Hits:
    """Nearest surface along each of N rays.

    surface: (N,) int index into `Scene.surfaces`, -1 where nothing is hit;
    depth: (N,) depth Z of the hit in the casting camera (inf where nothing);
    p, q: (N,) material coordinates of the hit point on its surface.
    """

    surface: np.ndarray
    depth: np.ndarray
    p: np.ndarray
    q: np.ndarray


def cast_rays(scene, view, x, y):
    """Nearest surface hit by the rays of `view` through pixel positions x, y (N,)."""
    rx, ry = scene.camera.rays(x, y)
    depth = np.full(len(rx), np.inf)
    surface = np.full(len(rx), -1)
    p = np.zeros(len(rx))
    q = np.zeros(len(rx))
    pose = scene.pose(view)
    for index, item in enumerate(scene.surfaces):
        origin, axes = item.frame(time_of(view))
        plane = (pose.apply(origin), pose.rotate(axes))
        candidates = _candidate_rays(plane, item.shape, rx, ry)
        hit_depth, hit_p, hit_q = intersect(plane, rx[candidates], ry[candidates])
        nearer = (hit_depth > _NEAR) & (hit_depth < depth[candidates]) & item.shape.contains(hit_p, hit_q)
        _assign(((depth, hit_depth), (surface, index), (p, hit_p), (q, hit_q)), candidates, nearer)
    return Hits(surface, depth, p, q)


def _assign(pairs, candidates, chosen):
    """target[candidates][chosen] = values[chosen] in place, for each (target, values) pair.

    `values` may be a scalar; `candidates` Ellipsis means all rays.
    """
    if candidates is Ellipsis:
        for target, values in pairs:
            np.copyto(target, values, where=chosen)
        return
    rows = candidates[chosen]
    for target, values in pairs:
        target[rows] = values[chosen] if np.ndim(values) else values


def intersect(plane, rx, ry):
    """Depth Z and material coordinates p, q, each (M,), where rays (rx, ry, 1) meet a plane.

    plane: origin o (3,) and axes (2, 3) a1, a2 in camera coordinates, normal
    n = a1 x a2. A ray X = Z r meets it at Z = (n . o) / (n . r); then
    p = a1 . (Z r - o) and q = a2 . (Z r - o).
    """
    origin, axes = plane
    normal = np.cross(axes[0], axes[1])
    with np.errstate(divide="ignore"):
        depth = (normal @ origin) / (normal[0] * rx + normal[1] * ry + normal[2])
    p = depth * (axes[0, 0] * rx + axes[0, 1] * ry + axes[0, 2]) - axes[0] @ origin
    q = depth * (axes[1, 0] * rx + axes[1, 1] * ry + axes[1, 2]) - axes[1] @ origin
    return depth, p, q


def _candidate_rays(plane, shape, rx, ry):
    """Indices (M,) of the rays that may hit a bounded shape: those inside its image box.

    The shape lies in the box of its bounds; a box in front of the camera
    projects to a convex quadrilateral, so the rays between its corners'
    extreme directions cover it. Objects cover small parts of the image, so
    this culling is what keeps casting fast. Returns Ellipsis (index all,
    without copying) for an unbounded shape or a box reaching behind the camera.
    """
    bounds = shape.bounds()
    if bounds is None:
        return Ellipsis
    origin, axes = plane
    signs = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
    corners = origin + (signs * bounds) @ axes
    if np.any(corners[:, 2] <= _NEAR):
        return Ellipsis
    corner_rx, corner_ry = corners[:, 0] / corners[:, 2], corners[:, 1] / corners[:, 2]
    # The margin keeps rays exactly on the outline despite round-off.
    margin = 1e-9
    inside = (rx >= corner_rx.min() - margin) & (rx <= corner_rx.max() + margin)
    inside &= (ry >= corner_ry.min() - margin) & (ry <= corner_ry.max() + margin)
    return np.flatnonzero(inside)


def shade(scene, hits):
    """Texture colours (N, 3) float32 of the hit points; black where no surface is hit."""
    colours = np.zeros((len(hits.surface), 3), dtype=np.float32)
    # A stable sort of small integers is a radix sort in NumPy: grouping the
    # rays by surface this way costs O(N), unlike one mask per surface.
    order = np.argsort(hits.surface.astype(np.int16), kind="stable")
    starts = np.searchsorted(hits.surface[order], np.arange(len(scene.surfaces) + 1))
    for index, (start, end) in enumerate(zip(starts[:-1], starts[1:])):
        rays = order[start:end]
        colours[rays] = scene.surfaces[index].texture(hits.p[rays], hits.q[rays])
    return colours


def illuminate(scene, view, colours):
    """Apply the frame's global gain g and bias b: clip(g c + b, 0, 1)."""
    gain, bias = scene.illumination[time_of(view)].astype(np.float32)
    return np.clip(gain * colours + bias, 0.0, 1.0)


def pixel_hits(scene, view):
    """Hits of the rays through every pixel centre of `view`, flattened in row order."""
    x, y = scene.camera.pixel_grid()
    return cast_rays(scene, view, x.ravel(), y.ravel())


def render(scene, view, hits):
    """The image (height, width, 3) float32 in [0, 1] of `view` from its pixel hits."""
    camera = scene.camera
    image = illuminate(scene, view, shade(scene, hits))
    return image.reshape(camera.height, camera.width, 3)
