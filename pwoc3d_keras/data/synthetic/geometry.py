"""Rectified pinhole stereo rig, rigid transforms and rotations.

Conventions: camera coordinates have x to the right, y down and z along the
optical axis. Pixel (x, y) denotes the centre of column x, row y (the
convention of `cv2.remap`). The world frame is the left camera at t.
"""

import dataclasses

import numpy as np


def rotation_matrix(rotation_vector):
    """Rotation matrix (3, 3) of an axis-angle vector (3,), by Rodrigues' formula.

    R = I + sin(theta) K + (1 - cos(theta)) K^2, with theta = |r| and K the
    cross-product matrix of the unit axis r / theta.
    """
    rotation_vector = np.asarray(rotation_vector, dtype=np.float64)
    theta = np.linalg.norm(rotation_vector)
    if theta < 1e-12:
        return np.eye(3)
    kx, ky, kz = rotation_vector / theta
    k = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)


@dataclasses.dataclass(frozen=True)
class Pose:
    """World-to-camera transform X_camera = R X_world + t.

    rotation: (3, 3); translation: (3,).
    """

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def identity(cls):
        return cls(np.eye(3), np.zeros(3))

    def apply(self, points):
        """Points (..., 3) in the world frame -> the same points in camera coordinates."""
        return points @ self.rotation.T + self.translation

    def rotate(self, vectors):
        """Directions (..., 3) in the world frame -> camera coordinates (no translation)."""
        return vectors @ self.rotation.T

    def shifted(self, offset):
        """The pose of a camera translated by `offset` (3,) along its own axes.

        A camera whose centre lies at +offset in this camera's frame sees a point
        at X_camera - offset, hence t' = t - offset.
        """
        return Pose(self.rotation, self.translation - np.asarray(offset, dtype=np.float64))


@dataclasses.dataclass(frozen=True)
class StereoCamera:
    """Rectified stereo rig: two identical pinhole cameras, the right one at +baseline along x.

    A point at depth Z projects to x = f X / Z + cx, y = f Y / Z + cy in the left
    camera and to x - d in the right one, with disparity d = f B / Z.
    """

    focal: float
    cx: float
    cy: float
    baseline: float
    height: int
    width: int

    @classmethod
    def centred(cls, height, width, focal, baseline):
        """A rig whose principal point is the centre of the (height, width) image."""
        return cls(float(focal), (width - 1) / 2.0, (height - 1) / 2.0, float(baseline), int(height), int(width))

    def as_dict(self):
        """Intrinsics and baseline as plain floats: focal, cx, cy (pixels), baseline (scene units)."""
        return {"focal": self.focal, "cx": self.cx, "cy": self.cy, "baseline": self.baseline}

    def pixel_grid(self):
        """Coordinates x, y, each (height, width), of every pixel centre."""
        return np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))

    def rays(self, x, y):
        """Viewing directions (rx, ry, 1) through pixel positions x, y (...): rx, ry, each (...).

        With z = 1 the ray parameter of a hit equals the depth Z of the hit
        point; the x and y components are kept as separate arrays because
        NumPy is several times faster on contiguous 1D arrays than on the
        columns of an (N, 3) array.
        """
        return (x - self.cx) / self.focal, (y - self.cy) / self.focal

    def project(self, x, y, z):
        """Camera-frame point coordinates x, y, z (...) -> pixel x, y, each (...)."""
        return self.focal * x / z + self.cx, self.focal * y / z + self.cy

    def disparity(self, depth):
        """Disparity d = f B / Z in pixels of depth Z (any shape)."""
        return self.focal * self.baseline / depth

    def contains(self, x, y):
        """True where pixel position (x, y) lies on the image, i.e. inside the pixels' areas."""
        return (x >= -0.5) & (x < self.width - 0.5) & (y >= -0.5) & (y < self.height - 0.5)
