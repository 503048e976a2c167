"""Random scene descriptions: camera, surfaces and their motion, ego-motion, illumination.

Lengths are in metres (any unit works: only ratios reach the pixels). Angles
are in radians; where a motion is given "as a fraction of depth" it is an
angle as seen from the camera, so its size in pixels is that fraction times
the focal length, whatever the depth.
"""

import dataclasses

import numpy as np

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.synthetic.geometry import Pose, StereoCamera, rotation_matrix
from pwoc3d_keras.data.synthetic.surfaces import (
    ConvexPolygon,
    Ellipse,
    Rectangle,
    RigidMotion,
    Surface,
    Unbounded,
    NoiseTexture,
)


@dataclasses.dataclass(frozen=True)
class SceneOptions:
    """Ranges the random scenes are drawn from; `(low, high)` pairs are uniform ranges.

    With the defaults at 512 pixels width (focal 410 px, baseline 0.54 m)
    disparities span about 2..60 px (background 3..6 px) and the largest flow
    of a sample is about 25 px on average, rarely above 45 px. Pixel sizes
    scale with the image width.
    """

    focal_ratio: float = 0.8  # focal length / image width
    baseline: float = 0.54
    num_objects: tuple = (3, 8)
    object_depth: tuple = (4.5, 25.0)  # drawn uniformly in inverse depth
    background_depth: tuple = (40.0, 80.0)
    object_size: tuple = (0.08, 0.3)  # half extent, as a fraction of depth
    object_tilt: float = 0.6  # largest angle between a surface normal and the optical axis
    background_tilt: float = 0.3
    object_shift: float = 0.02  # largest sideways motion, as a fraction of depth
    object_depth_change: tuple = (-0.1, 0.05)  # relative; negative approaches the camera
    object_rotation: float = 0.06  # largest rotation angle of an object
    ego_forward: tuple = (0.0, 0.2)
    ego_sideways: float = 0.05  # largest sideways and vertical motion of the rig
    ego_rotation: float = 0.01  # largest rotation angle of the rig about each axis
    illumination_change: float = 1.0  # 0 = none; 1 = gain 1 +- 0.05 and bias +- 0.02 per frame
    texel_size: tuple = (1.0, 2.0)  # pixels per texture sample, seen frontally at the surface's depth
    texture_falloff: tuple = (0.5, 1.5)  # exponent b of the noise's amplitude spectrum 1 / frequency^b
    # Standard deviation of each colour channel: a number, or a (low, high)
    # range from which each surface draws its own.
    texture_contrast: float | tuple = 0.12
    texture_tile: int = 128  # texture samples per side of the periodic tile


@dataclasses.dataclass(frozen=True)
class Scene:
    """Everything the renderer and the ground truth need for one sample.

    surfaces: the background first, then the objects. ego_motion: the pose of
    the left camera at t+1 (world = left camera at t). illumination: (2, 2),
    per frame t, t+1 a gain and a bias applied to the colours of both cameras.
    """

    camera: StereoCamera
    surfaces: tuple
    ego_motion: Pose
    illumination: np.ndarray

    def pose(self, view):
        """World-to-camera pose of a view named as in `IMAGE_KEYS` ("left_t0", ...)."""
        left = Pose.identity() if time_of(view) == 0 else self.ego_motion
        if view.startswith("right"):
            return left.shifted([self.camera.baseline, 0.0, 0.0])
        return left


def time_of(view):
    """0 for the views at t, 1 for the views at t+1."""
    if view not in IMAGE_KEYS:
        raise ValueError(f"unknown view {view!r}; expected one of {IMAGE_KEYS}")
    return int(view.endswith("t1"))


def stereo_camera(height, width, options):
    """The rig of a (height, width) image: centred principal point, focal options.focal_ratio * width."""
    return StereoCamera.centred(height, width, options.focal_ratio * width, options.baseline)


def random_scene(rng, camera, options):
    """Draw a scene seen by `camera` from `np.random.Generator` rng."""
    num_objects = rng.integers(options.num_objects[0], options.num_objects[1], endpoint=True)
    surfaces = [random_background(rng, camera, options)]
    surfaces += [random_object(rng, camera, options) for _ in range(num_objects)]
    return Scene(camera, tuple(surfaces), random_ego_motion(rng, options), random_illumination(rng, options))


def random_background(rng, camera, options):
    """A static, slightly slanted unbounded plane far away.

    Its tilt must stay small enough for every ray of both cameras to meet it
    in front of the camera (0.3 rad leaves a wide margin at focal_ratio 0.8),
    so that every pixel sees some surface.
    """
    depth = rng.uniform(*options.background_depth)
    axes = random_axes(rng, options.background_tilt)
    texture = random_texture(rng, camera, depth, options)
    return Surface(Unbounded(), texture, np.array([0.0, 0.0, depth]), axes, RigidMotion.identity())


def random_object(rng, camera, options):
    """A planar patch roughly facing the camera, centred on a random pixel, moving rigidly."""
    depth = 1.0 / rng.uniform(1.0 / options.object_depth[1], 1.0 / options.object_depth[0])
    x = rng.uniform(0.05, 0.95) * camera.width
    y = rng.uniform(0.05, 0.95) * camera.height
    origin = depth * np.array([*camera.rays(x, y), 1.0])
    size = depth * rng.uniform(*options.object_size)
    shape = random_shape(rng, size)
    axes = random_axes(rng, options.object_tilt)
    texture = random_texture(rng, camera, depth, options)
    return Surface(shape, texture, origin, axes, random_object_motion(rng, depth, options))


def random_shape(rng, size):
    """A rectangle, an ellipse or a convex polygon with half extents in [size / 2, size]."""
    half_p, half_q = size * rng.uniform(0.5, 1.0, size=2)
    kind = rng.integers(3)
    if kind == 0:
        return Rectangle(half_p, half_q)
    if kind == 1:
        return Ellipse(half_p, half_q)
    # Vertices on an ellipse in increasing angle always form a convex,
    # counter-clockwise polygon; the jitter keeps it irregular.
    count = rng.integers(3, 8)
    angles = (np.arange(count) + rng.uniform(-0.3, 0.3, size=count)) * (2.0 * np.pi / count)
    return ConvexPolygon(np.stack([half_p * np.cos(angles), half_q * np.sin(angles)], axis=1))


def random_axes(rng, max_tilt):
    """Orthonormal in-plane axes (2, 3) of a plane whose normal is within max_tilt of the z axis.

    The plane z = const is spun by a uniform angle about z, then tilted by an
    angle in [0, max_tilt] about a random axis in the image plane.
    """
    spin = rng.uniform(0.0, 2.0 * np.pi)
    in_plane = np.array([[np.cos(spin), np.sin(spin), 0.0], [-np.sin(spin), np.cos(spin), 0.0]])
    azimuth = rng.uniform(0.0, 2.0 * np.pi)
    tilt = rotation_matrix(rng.uniform(0.0, max_tilt) * np.array([np.cos(azimuth), np.sin(azimuth), 0.0]))
    return in_plane @ tilt.T


def random_texture(rng, camera, depth, options):
    """Coloured fractal noise whose texels, seen frontally at `depth`, span options.texel_size pixels.

    A texel of s pixels at depth Z measures s Z / f scene units.
    """
    contrast = options.texture_contrast
    # A fixed contrast draws nothing, so scenes drawn with one stay as they were.
    if not np.isscalar(contrast):
        contrast = rng.uniform(*contrast)
    texel_size = rng.uniform(*options.texel_size) * depth / camera.focal
    noise = periodic_noise(rng, options.texture_tile, rng.uniform(*options.texture_falloff))
    # Mixing three independent fields with unit-norm columns keeps unit
    # variance per channel while correlating the channels, as natural colours are.
    mix = rng.normal(size=(3, 3))
    mix /= np.linalg.norm(mix, axis=0)
    tile = rng.uniform(0.3, 0.7, size=3) + contrast * (noise @ mix)
    return NoiseTexture(np.clip(tile, 0.0, 1.0).astype(np.float32), texel_size)


def periodic_noise(rng, size, falloff):
    """Three periodic Gaussian noise fields (size, size, 3) with amplitude spectrum 1 / r^falloff.

    r is the frequency in cycles per texel; frequencies above 1/4 are cut so
    that bilinear interpolation of the texels shows no blocky detail. Each
    field is scaled to zero mean and unit standard deviation.
    """
    radius = np.hypot(np.fft.fftfreq(size)[:, None], np.fft.rfftfreq(size)[None, :])
    amplitude = np.where((radius > 0) & (radius <= 0.25), np.maximum(radius, 1.0 / size) ** -falloff, 0.0)
    shape = (3,) + radius.shape
    spectrum = amplitude * (rng.normal(size=shape) + 1j * rng.normal(size=shape))
    noise = np.fft.irfft2(spectrum, s=(size, size))
    noise = (noise - noise.mean(axis=(1, 2), keepdims=True)) / noise.std(axis=(1, 2), keepdims=True)
    return np.moveaxis(noise, 0, -1)


def random_object_motion(rng, depth, options):
    """Sideways shift and depth change proportional to depth, and a small rotation."""
    shift = depth * rng.uniform(-options.object_shift, options.object_shift, size=2)
    depth_change = depth * rng.uniform(*options.object_depth_change)
    axis = rng.normal(size=3)
    angle = rng.uniform(0.0, options.object_rotation)
    rotation = rotation_matrix(angle * axis / np.linalg.norm(axis))
    return RigidMotion(rotation, np.array([shift[0], shift[1], depth_change]))


def random_ego_motion(rng, options):
    """Pose of the left camera at t+1: mostly forward motion and a small rotation.

    With camera centre c and orientation R (camera-to-world is R^T), the
    world-to-camera pose is X_camera = R (X - c), i.e. t = -R c.
    """
    sideways = rng.uniform(-options.ego_sideways, options.ego_sideways, size=2)
    centre = np.array([sideways[0], sideways[1], rng.uniform(*options.ego_forward)])
    rotation = rotation_matrix(rng.uniform(-options.ego_rotation, options.ego_rotation, size=3))
    return Pose(rotation, -rotation @ centre)


def random_illumination(rng, options):
    """Gain and bias (2, 2) per frame t, t+1, shared by the left and right images."""
    gain = 1.0 + 0.05 * options.illumination_change * rng.uniform(-1.0, 1.0, size=2)
    bias = 0.02 * options.illumination_change * rng.uniform(-1.0, 1.0, size=2)
    return np.stack([gain, bias], axis=1)
