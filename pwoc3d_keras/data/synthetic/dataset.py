"""The built-in procedural stereo scene flow dataset, in memory and on disk.

Disk layout written by `SyntheticScenes.write(root)` and read by
`SyntheticScenesOnDisk(root)`:

    root/synthetic.json            camera, seed, height, width, names, scene options
    root/<name>/left_t0.png ...    the four images, 8-bit RGB
    root/<name>/scene_flow.sfl     forward ground truth u, v, d0, d1
    root/<name>/scene_flow_backward.sfl
    root/<name>/occlusion.png      visibility in right_t0, left_t1, right_t1 as R, G, B (0 or 255)
    root/<name>/object_map.png     8-bit grey, 255 on objects

`SyntheticScenes.write_sequences(root)` writes the images alone, each sample
as a two-frame stereo sequence, the layout `pwoc3d predict` and self-supervised
training read:

    root/<name>/left/0.png, 1.png     left t, left t+1
    root/<name>/right/0.png, 1.png    right t, right t+1

8-bit PNG rounds each colour to the nearest multiple of 1/255, so images read
back differ from the in-memory ones by at most 1/510; ground truth and masks
round-trip exactly. `valid` and `valid_backward` are all ones (synthetic
ground truth is known everywhere) and are not stored.
"""

import collections.abc
import dataclasses
import json
import operator
import pathlib

import numpy as np

from pwoc3d_keras.constants import SIZE_MULTIPLE
from pwoc3d_keras.contract import (
    GT_OBJECT_MAP,
    GT_OCCLUSION,
    GT_SCENE_FLOW,
    GT_SCENE_FLOW_BACKWARD,
    GT_VALID,
    GT_VALID_BACKWARD,
    IMAGE_KEYS,
    SAMPLE_KEYS,
    check_sample_keys,
    image_paths,
)
from pwoc3d_keras.data.synthetic import ground_truth, render
from pwoc3d_keras.data.synthetic.scene import SceneOptions, random_scene, stereo_camera
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open
from pwoc3d_keras.io.images import read_image, write_image
from pwoc3d_keras.io.sfl import read_sfl, write_sfl

METADATA_FILE = "synthetic.json"
_FLOW_FILES = {GT_SCENE_FLOW: "scene_flow.sfl", GT_SCENE_FLOW_BACKWARD: "scene_flow_backward.sfl"}


def render_sample(scene, keys=SAMPLE_KEYS):
    """The sample dict (the `keys` of `contract.SAMPLE_KEYS`, float32 arrays) of a scene.

    Only what `keys` asks for is computed: the occlusion masks cast three more
    rays per pixel, a quarter of a sample's cost, which training never reads.
    """
    hits = {view: render.pixel_hits(scene, view) for view in IMAGE_KEYS}
    sample = {view: render.render(scene, view, hits[view]) for view in IMAGE_KEYS}

    def everywhere_valid():
        return np.ones((scene.camera.height, scene.camera.width, 4), np.float32)

    ground_truths = {
        GT_SCENE_FLOW: lambda: ground_truth.scene_flow(scene, hits["left_t0"], "left_t1"),
        GT_SCENE_FLOW_BACKWARD: lambda: ground_truth.scene_flow(scene, hits["left_t1"], "left_t0"),
        GT_VALID: everywhere_valid,
        GT_VALID_BACKWARD: everywhere_valid,
        GT_OBJECT_MAP: lambda: ground_truth.object_map(scene, hits["left_t0"]),
        GT_OCCLUSION: lambda: ground_truth.occlusion(scene, hits["left_t0"]),
    }
    sample.update({key: ground_truths[key]() for key in keys if key in ground_truths})
    return {key: sample[key] for key in keys}


class SyntheticScenes(collections.abc.Sequence):
    """Random textured planes moving in front of a moving stereo rig, rendered on the fly.

    Args:
        num_samples: number of samples.
        height, width: image size in pixels, each at least 64.
        seed: sample i depends only on (seed, i).
        sample_keys: the keys of `contract.SAMPLE_KEYS` a sample holds (the
            images always among them); by default all. A training source asks
            for `contract.TRAINING_KEYS` and renders faster; what it holds is
            the same as the full sample's, key for key.
        **scene_options: fields of `SceneOptions` (e.g. `illumination_change=0`).

    A sample holds the `sample_keys` of these: the four images float32
    (height, width, 3) in [0, 1]; `scene_flow` and `scene_flow_backward` float32 (height, width, 4)
    u, v, d0, d1 in pixels, exact from the geometry for every pixel of left_t0
    (resp. left_t1); `valid`, `valid_backward` all ones; `object_map`
    (height, width) 1 on objects; `occlusion` (height, width, 3), 1 where the
    point of left_t0 is visible in right_t0, left_t1, right_t1. Names are like
    "synthetic_000042".
    """

    def __init__(self, num_samples, height=256, width=512, seed=0, sample_keys=SAMPLE_KEYS, **scene_options):
        self.num_samples = operator.index(num_samples)
        if self.num_samples < 0:
            raise ValueError(f"num_samples must be >= 0, got {num_samples}")
        if operator.index(seed) < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        if height < SIZE_MULTIPLE or width < SIZE_MULTIPLE:
            raise ValueError(f"image size must be at least {SIZE_MULTIPLE}x{SIZE_MULTIPLE}, got {height}x{width}")
        self.height, self.width, self.seed = int(height), int(width), int(seed)
        check_sample_keys(tuple(sample_keys))
        self.sample_keys = tuple(key for key in SAMPLE_KEYS if key in sample_keys)
        self.options = _scene_options(scene_options)
        self._camera = stereo_camera(self.height, self.width, self.options)
        self.names = [f"synthetic_{index:06d}" for index in range(self.num_samples)]

    @property
    def camera(self):
        """Intrinsics and baseline shared by all samples: focal, cx, cy (pixels), baseline (metres)."""
        return self._camera.as_dict()

    def __len__(self):
        return self.num_samples

    def scene(self, index):
        """The random `Scene` behind sample `index` (geometry, motion, illumination)."""
        index = _checked_index(index, self.num_samples)
        rng = np.random.default_rng([self.seed, index])
        return random_scene(rng, self._camera, self.options)

    def __getitem__(self, index):
        return render_sample(self.scene(index), self.sample_keys)

    def write(self, root):
        """Render every sample and write it under `root` (layout in the module docstring).

        The description file is written last, so an interrupted write leaves a
        folder that `SyntheticScenesOnDisk` refuses rather than half reads.
        """
        if self.sample_keys != SAMPLE_KEYS:
            missing = [key for key in SAMPLE_KEYS if key not in self.sample_keys]
            raise ValueError(f"the disk layout stores every sample key; these scenes leave out {missing}")
        root = pathlib.Path(root)
        root.mkdir(parents=True, exist_ok=True)
        for name, sample in zip(self.names, self):
            write_sample(root / name, sample)
        metadata = {
            "camera": self.camera,
            "seed": self.seed,
            "height": self.height,
            "width": self.width,
            "names": self.names,
            "scene_options": dataclasses.asdict(self.options),
        }
        with atomic_open(root / METADATA_FILE, "w") as f:
            json.dump(metadata, f, indent=2)

    def write_sequences(self, root, progress=None):
        """Render every sample and write its four images under `root` as a stereo sequence of two frames.

        Layout in the module docstring: ground truth is left out, so the folder
        is what a user's own stereo rig gives. `progress`, if given, is called
        with the number of samples written after each one.
        """
        root = pathlib.Path(root)
        for index, name in enumerate(self.names):
            sample = render_sample(self.scene(index), IMAGE_KEYS)
            paths = image_paths(lambda camera, time: root / name / camera / f"{time}.png")
            for key, path in paths.items():
                path.parent.mkdir(parents=True, exist_ok=True)
                write_image(path, sample[key])
            if progress is not None:
                progress(index + 1)

    @classmethod
    def from_directory(cls, root):
        """The samples that `write` stored under `root`, as a `SyntheticScenesOnDisk`."""
        return SyntheticScenesOnDisk(root)


class SyntheticScenesOnDisk(collections.abc.Sequence):
    """Samples written by `SyntheticScenes.write`, read lazily; same keys, names and camera."""

    sample_keys = SAMPLE_KEYS

    def __init__(self, root):
        self.root = pathlib.Path(root)
        path = self.root / METADATA_FILE
        try:
            metadata = json.loads(path.read_text())
            self.camera = {key: float(metadata["camera"][key]) for key in ("focal", "cx", "cy", "baseline")}
            self.seed, self.height, self.width = metadata["seed"], metadata["height"], metadata["width"]
            self.names = [str(name) for name in metadata["names"]]
        except (ValueError, KeyError, TypeError) as error:
            raise FormatError(f"{path}: not a synthetic dataset description ({error!r})") from None

    def __len__(self):
        return len(self.names)

    def __getitem__(self, index):
        return read_sample(self.root / self.names[_checked_index(index, len(self))], (self.height, self.width))


def write_sample(folder, sample):
    """Write one sample's images, ground truth and masks into `folder`, each file atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    for key in IMAGE_KEYS + (GT_OCCLUSION,):
        write_image(folder / f"{key}.png", sample[key])
    write_image(folder / "object_map.png", sample[GT_OBJECT_MAP])
    for key, filename in _FLOW_FILES.items():
        write_sfl(folder / filename, sample[key])


def read_sample(folder, size):
    """Read what `write_sample` wrote into `folder`; `size` (height, width) is checked."""
    sample = {key: read_image(folder / f"{key}.png") for key in IMAGE_KEYS + (GT_OCCLUSION,)}
    sample[GT_OBJECT_MAP] = read_image(folder / "object_map.png")[..., 0]
    for key, filename in _FLOW_FILES.items():
        sample[key] = read_sfl(folder / filename)
    for key, array in sample.items():
        if array.shape[:2] != tuple(size):
            raise FormatError(f"{folder}: {key} has size {array.shape[:2]}, expected {tuple(size)}")
    sample[GT_VALID] = np.ones_like(sample[GT_SCENE_FLOW])
    sample[GT_VALID_BACKWARD] = np.ones_like(sample[GT_SCENE_FLOW_BACKWARD])
    return {key: sample[key] for key in SAMPLE_KEYS}


def _scene_options(scene_options):
    """`SceneOptions` from keyword arguments, naming any unknown one."""
    known = {field.name for field in dataclasses.fields(SceneOptions)}
    unknown = sorted(set(scene_options) - known)
    if unknown:
        raise ValueError(f"unknown scene option(s) {unknown}; expected some of {sorted(known)}")
    return SceneOptions(**scene_options)


def _checked_index(index, length):
    """A non-negative index into a sequence of `length`; negative ones count from the end."""
    index = operator.index(index)
    if not -length <= index < length:
        raise IndexError(f"sample index {index} out of range for {length} samples")
    return index % length
