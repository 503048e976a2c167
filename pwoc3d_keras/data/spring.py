"""Spring (stereo scene flow benchmark), read from the folders as published.

Layout under `root/spring/` (`SCENE` like "0001", `FFFF` the frame, from 0001):

    train/SCENE/frame_left/frame_left_FFFF.png          (and frame_right)
    train/SCENE/disp1_left/disp1_left_FFFF.dsp5         d0
    train/SCENE/disp2_FW_left/disp2_FW_left_FFFF.dsp5   d1 of f -> f+1 in left f's grid
    train/SCENE/disp2_BW_left/disp2_BW_left_FFFF.dsp5   d1 of f -> f-1
    train/SCENE/flow_FW_left/flow_FW_left_FFFF.flo5     u, v of f -> f+1 (and flow_BW_left)
    test/SCENE/frame_left, frame_right                  images only

The ground truth is stored at twice the image resolution in each direction;
like the authors, the reader keeps every second row and column ([::2, ::2]) so
that it lies on the image grid. A sample is the pair of frames (f, f+1) of one
scene, with the ground truth of both directions: `scene_flow` from frame f's FW
files and `scene_flow_backward` (f+1 -> f, in left f+1's grid) from disp1,
disp2_BW and flow_BW of frame f+1.
"""

import collections.abc
import errno
import operator
import pathlib
import re

import numpy as np

from pwoc3d_keras.contract import BACKWARD_KEYS, FORWARD_KEYS, IMAGE_KEYS, image_paths
from pwoc3d_keras.data.finite_scene_flow import finite_scene_flow
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.images import read_image
from pwoc3d_keras.io.spring_h5 import read_spring_disparity, read_spring_flow

SPLITS = ("train", "val", "all", "test")
# Every VALIDATION_STRIDE-th training scene (sorted by name), starting with the
# VALIDATION_STRIDE-th, validates: about 25 %, like the authors' random 25 %
# but reproducible without their seed.
VALIDATION_STRIDE = 4
GROUND_TRUTH_KEYS = FORWARD_KEYS + BACKWARD_KEYS
_GROUND_TRUTH_FOLDERS = ("disp1_left", "disp2_FW_left", "disp2_BW_left", "flow_FW_left", "flow_BW_left")
_FRAME_FILE = re.compile(r"frame_left_(\d{4})\.png")


def split_scenes(scene_names, split):
    """The scenes of `split` among the training `scene_names`, sorted.

    "val" takes every fourth sorted scene, starting with the fourth
    (sorted[3::4]); "train" the others; "all" every scene.
    """
    if split not in ("train", "val", "all"):
        raise ValueError(f"unknown Spring training split {split!r}; expected 'train', 'val' or 'all'")
    ordered = sorted(scene_names)
    validation = ordered[VALIDATION_STRIDE - 1::VALIDATION_STRIDE]
    return {
        "train": [scene for scene in ordered if scene not in validation],
        "val": validation,
        "all": ordered,
    }[split]


class Spring(collections.abc.Sequence):
    """Spring frame pairs of one split, loaded lazily.

    Args:
        root: the folder that contains `spring/`.
        split: "train", "val", "all" (see `split_scenes`) or "test" (images
            only, every scene of `spring/test`).
        camera: the reference camera; only "left", because the network takes
            disparity as a leftward shift from the reference image, and the
            right camera's views would first need mirroring.
        scenes: optional scene names that replace the split's scenes (taken
            from `spring/test` for "test", `spring/train` otherwise).

    A sample holds the four images, float32 (height, width, 3) RGB in [0, 1];
    outside "test" also `scene_flow`, `valid`, `scene_flow_backward` and
    `valid_backward`, float32 (height, width, 4): u, v, d0, d1 in pixels, 0
    where unknown (NaN or infinite in the files), and 1 where that channel is
    known. Names are like "0001/0005" (scene, frame at t0).

    Raises:
        ValueError: an unknown split or camera.
        FileNotFoundError: a folder the split needs is missing (when built) or
            a file is missing (when a sample is read).
        FormatError: a file is malformed, or the ground truth is not twice
            the size of the images.
    """

    def __init__(self, root, split="train", camera="left", scenes=None):
        if split not in SPLITS:
            raise ValueError(f"unknown Spring split {split!r}; expected one of {SPLITS}")
        if camera != "left":
            raise ValueError(f"Spring camera {camera!r} is not supported; the reference camera must be 'left'")
        self.root = pathlib.Path(root)
        self.split = split
        self._has_ground_truth = split != "test"
        self._folder = self.root / "spring" / ("train" if self._has_ground_truth else "test")
        _require_folder(self._folder)
        if scenes is None:
            scenes = sorted(path.name for path in self._folder.iterdir() if path.is_dir())
            if self._has_ground_truth:
                scenes = split_scenes(scenes, split)
        self._samples = [(scene, frame) for scene in scenes for frame in self._pair_starts(scene)]
        self.names = [f"{scene}/{frame:04d}" for scene, frame in self._samples]
        self.sample_keys = IMAGE_KEYS + (GROUND_TRUTH_KEYS if self._has_ground_truth else ())

    def __len__(self):
        return len(self._samples)

    def __getitem__(self, index):
        scene, frame = self._samples[operator.index(index)]
        sample = self._read_images(scene, frame)
        if self._has_ground_truth:
            grid = sample["left_t0"].shape[:2]
            forward = self._read_ground_truth(scene, frame, "FW", grid)
            backward = self._read_ground_truth(scene, frame + 1, "BW", grid)
            sample.update(zip(FORWARD_KEYS, forward))
            sample.update(zip(BACKWARD_KEYS, backward))
        return sample

    def _pair_starts(self, scene):
        """The frames f of `scene` whose successor f+1 also has a left image."""
        folders = ["frame_left", "frame_right"] + (list(_GROUND_TRUTH_FOLDERS) if self._has_ground_truth else [])
        for name in folders:
            _require_folder(self._folder / scene / name)
        frames = {int(match[1]) for path in (self._folder / scene / "frame_left").iterdir()
                  if (match := _FRAME_FILE.fullmatch(path.name))}
        return sorted(frame for frame in frames if frame + 1 in frames)

    def _read_images(self, scene, frame):
        paths = image_paths(lambda camera, time: self._image_path(scene, camera, frame + time))
        images = {key: read_image(path) for key, path in paths.items()}
        for key, path in paths.items():
            if images[key].shape != images["left_t0"].shape:
                raise FormatError(f"{path}: size {images[key].shape[:2]} does not match "
                                  f"the sample's left_t0 {images['left_t0'].shape[:2]}")
        return images

    def _image_path(self, scene, camera, frame):
        return self._folder / scene / f"frame_{camera}" / f"frame_{camera}_{frame:04d}.png"

    def _read_ground_truth(self, scene, frame, direction, grid):
        """Return (scene_flow, valid) of `frame` in `direction` ("FW" or "BW"), on the image grid."""
        paths = {
            "disp1": self._gt_path(scene, "disp1_left", frame, "dsp5"),
            "disp2": self._gt_path(scene, f"disp2_{direction}_left", frame, "dsp5"),
            "flow": self._gt_path(scene, f"flow_{direction}_left", frame, "flo5"),
        }
        stored = {
            "disp1": read_spring_disparity(paths["disp1"]),
            "disp2": read_spring_disparity(paths["disp2"]),
            "flow": read_spring_flow(paths["flow"]),
        }
        full = (2 * grid[0], 2 * grid[1])
        for key, path in paths.items():
            if stored[key].shape[:2] != full:
                raise FormatError(f"{path}: size {stored[key].shape[:2]} is not twice the images' {tuple(grid)}")
        flow, d0, d1 = (stored[key][::2, ::2] for key in ("flow", "disp1", "disp2"))
        values = np.stack([flow[..., 0], flow[..., 1], d0, d1], axis=-1)
        return finite_scene_flow(values)

    def _gt_path(self, scene, folder, frame, extension):
        return self._folder / scene / folder / f"{folder}_{frame:04d}.{extension}"


def _require_folder(folder):
    if not folder.is_dir():
        raise FileNotFoundError(errno.ENOENT, "Spring folder not found", str(folder))
