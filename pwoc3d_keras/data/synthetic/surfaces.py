"""Planar textured surfaces: their outline, their texture and their rigid motion.

Every quantity of a surface lives in its own 2D material coordinates (p, q),
the coordinates along its two in-plane unit axes measured from its origin. A
point keeps its material coordinates when the surface moves, so its colour is
the same in every camera and at both times, and its position at t+1 follows
exactly from its position at t.
"""

import dataclasses

import numpy as np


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

    colour(p, q) = bilinear interpolation of `tile` (T, T, 3) at texel
    coordinates (p / texel_size, q / texel_size), the tile repeating
    periodically; texel_size is in scene units.
    """

    tile: np.ndarray
    texel_size: float

    def __call__(self, p, q):
        """Colours (N, 3) float32 at material coordinates p, q, each (N,)."""
        size = self.tile.shape[0]
        u = (p / self.texel_size).astype(np.float32)
        v = (q / self.texel_size).astype(np.float32)
        u0, v0 = np.floor(u), np.floor(v)
        fu, fv = (u - u0)[:, None], (v - v0)[:, None]
        column, row = u0.astype(np.int64) % size, v0.astype(np.int64) % size
        column1, row1 = (column + 1) % size, (row + 1) % size
        texels = self.tile.reshape(-1, 3)
        row, row1 = row * size, row1 * size
        top_left = texels.take(row + column, axis=0)
        top = top_left + fu * (texels.take(row + column1, axis=0) - top_left)
        bottom_left = texels.take(row1 + column, axis=0)
        bottom = bottom_left + fu * (texels.take(row1 + column1, axis=0) - bottom_left)
        return top + fv * (bottom - top)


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
