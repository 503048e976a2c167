"""Planar textured surfaces: their outline, their texture and their rigid motion.

Every quantity of a surface lives in its own 2D material coordinates (p, q),
the coordinates along its two in-plane unit axes measured from its origin. A
point keeps its material coordinates when the surface moves, so its colour is
the same in every camera and at both times, and its position at t+1 follows
exactly from its position at t.
"""

import dataclasses

import cv2
import numpy as np

_MAP_COLUMNS = 1024


@dataclasses.dataclass(frozen=True)
class Unbounded:
    """The whole plane (the background)."""

    def contains(self, p, q):
        return np.ones(np.shape(p), dtype=bool)

    def bounds(self):
        return None


@dataclasses.dataclass(frozen=True)
class Rectangle:
    """|p| <= half_width and |q| <= half_height."""

    half_width: float
    half_height: float

    def contains(self, p, q):
        return (np.abs(p) <= self.half_width) & (np.abs(q) <= self.half_height)

    def bounds(self):
        """Half extents (half_p, half_q) of the box centred on the origin that holds the shape."""
        return self.half_width, self.half_height


@dataclasses.dataclass(frozen=True)
class Ellipse:
    """(p / a)^2 + (q / b)^2 <= 1 with semi-axes a, b."""

    semi_axis_p: float
    semi_axis_q: float

    def contains(self, p, q):
        return (p / self.semi_axis_p) ** 2 + (q / self.semi_axis_q) ** 2 <= 1.0

    def bounds(self):
        return self.semi_axis_p, self.semi_axis_q


@dataclasses.dataclass(frozen=True)
class ConvexPolygon:
    """Convex polygon with vertices (k, 2) in counter-clockwise order in (p, q).

    A point is inside when it lies left of (or on) every directed edge
    v_j -> v_{j+1}: cross(v_{j+1} - v_j, x - v_j) >= 0.
    """

    vertices: np.ndarray

    def contains(self, p, q):
        inside = np.ones(np.shape(p), dtype=bool)
        for start, end in zip(self.vertices, np.roll(self.vertices, -1, axis=0)):
            edge = end - start
            inside &= edge[0] * (q - start[1]) - edge[1] * (p - start[0]) >= 0.0
        return inside

    def bounds(self):
        half_p, half_q = np.abs(self.vertices).max(axis=0)
        return half_p, half_q


@dataclasses.dataclass(frozen=True)
class NoiseTexture:
    """RGB texture, a continuous function of material coordinates (p, q).

    colour(p, q) = bilinear interpolation of `tile` (T, T, 3) float32 at texel
    coordinates (p / texel_size, q / texel_size), the tile repeating
    periodically; texel_size is in scene units.
    """

    tile: np.ndarray
    texel_size: float

    def __call__(self, p, q):
        """Colours (N, 3) float32 at material coordinates p, q, each (N,)."""
        size = self.tile.shape[0]
        # Reducing modulo the period in float64 first keeps the float32 texel
        # coordinates that OpenCV takes precise far from the origin.
        u = np.mod(p / self.texel_size, size).astype(np.float32)
        v = np.mod(q / self.texel_size, size).astype(np.float32)
        return sample_periodic(self.tile, u, v)


def sample_periodic(tile, u, v):
    """Bilinear samples (N, 3) of a periodic `tile` (T, T, 3) at texel positions u, v (N,) in [0, T].

    cv2.remap takes maps of fewer than 32767 columns, so the positions are laid
    out in rows of `_MAP_COLUMNS`, the last row padded.
    """
    if len(u) == 0:
        return np.zeros((0, tile.shape[2]), dtype=tile.dtype)
    rows = -(-len(u) // _MAP_COLUMNS)
    padding = rows * _MAP_COLUMNS - len(u)
    map_u = np.pad(u, (0, padding)).reshape(rows, _MAP_COLUMNS)
    map_v = np.pad(v, (0, padding)).reshape(rows, _MAP_COLUMNS)
    samples = cv2.remap(tile, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return samples.reshape(-1, tile.shape[2])[: len(u)]


@dataclasses.dataclass(frozen=True)
class RigidMotion:
    """Motion of a surface between t and t+1 about its own origin o.

    X' = R (X - o) + o + T, so the origin moves to o + T and each in-plane axis
    a to R a. rotation R: (3, 3); translation T: (3,).
    """

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def identity(cls):
        return cls(np.eye(3), np.zeros(3))


@dataclasses.dataclass(frozen=True)
class Surface:
    """A textured planar patch at t and how it moves to t+1.

    origin: (3,) in the world frame at t; axes: (2, 3) orthonormal in-plane
    axes at t; a world point of the surface is origin + p axes[0] + q axes[1].
    """

    shape: object
    texture: NoiseTexture
    origin: np.ndarray
    axes: np.ndarray
    motion: RigidMotion

    def frame(self, time):
        """Origin (3,) and axes (2, 3) in the world frame at time 0 (t) or 1 (t+1)."""
        if time == 0:
            return self.origin, self.axes
        return self.origin + self.motion.translation, self.axes @ self.motion.rotation.T
