"""KITTI 2015 scene flow, read from the folders as the benchmark publishes them.

Layout under `root` (`%06d` is the scene index, `_10` time t, `_11` time t+1):

    training/image_2/%06d_10.png, %06d_11.png   left camera
    training/image_3/%06d_10.png, %06d_11.png   right camera
    training/disp_occ_0/%06d_10.png             d0 (also disp_noc_0)
    training/disp_occ_1/%06d_10.png             d1 in left t's grid (also disp_noc_1)
    training/flow_occ/%06d_10.png               u, v (also flow_noc)
    training/obj_map/%06d_10.png                uint8 object labels, 0 = background
    testing/image_2, testing/image_3            images only

KITTI has no backward ground truth, so samples carry no `scene_flow_backward`.
"""

import collections.abc
import errno
import operator
import pathlib

import numpy as np

from pwoc3d_keras.contract import GT_OBJECT_MAP, GT_SCENE_FLOW, GT_VALID, IMAGE_KEYS, image_paths
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.images import read_image, read_unchanged
from pwoc3d_keras.io.kitti_png import read_kitti_disparity, read_kitti_flow

# The authors' validation scenes, in their order (reference doc).
KITTI_VALIDATION_SCENES = (
    95, 159, 175, 37, 74, 93, 174, 40, 133, 131,
    150, 163, 39, 136, 169, 61, 197, 87, 32, 51,
)
_SCENES_PER_FOLDER = 200
_IMAGE_FOLDERS = {"left": "image_2", "right": "image_3"}
_GROUND_TRUTH_KINDS = ("occ", "noc")
_SPLIT_SCENES = {
    "train": tuple(sorted(set(range(_SCENES_PER_FOLDER)) - set(KITTI_VALIDATION_SCENES))),
    "val": KITTI_VALIDATION_SCENES,
    "all": tuple(range(_SCENES_PER_FOLDER)),
    "test": tuple(range(_SCENES_PER_FOLDER)),
}
_GROUND_TRUTH_KEYS = (GT_SCENE_FLOW, GT_VALID, GT_OBJECT_MAP)


class KittiSceneFlow(collections.abc.Sequence):
    """The KITTI 2015 scene flow scenes of one split, loaded lazily.

    Args:
        root: the folder that holds `training/` and `testing/`.
        split: "train" (the 180 training scenes outside the authors' validation
            split, ascending), "val" (`KITTI_VALIDATION_SCENES`, in that order),
            "all" (the 200 training scenes) or "test" (the 200 testing scenes,
            images only).
        ground_truth: "occ" (all pixels) or "noc" (pixels visible in both
            frames only).

    A sample holds the four images, float32 (height, width, 3) RGB in [0, 1];
    outside "test" also `scene_flow`, float32 (height, width, 4) u, v, d0, d1
    in pixels with 0 where unknown, `valid`, float32 (height, width, 4) 1 where
    that channel is known, and `object_map`, float32 (height, width) 1 on
    foreground objects. Names are like "000042_10".

    Raises:
        ValueError: an unknown split or ground-truth kind.
        FileNotFoundError: a folder the split needs is missing (when built) or
            a file is missing (when a sample is read).
        FormatError: a file is corrupt or its size does not match the images.
    """

    def __init__(self, root, split="train", ground_truth="occ"):
        if split not in _SPLIT_SCENES:
            raise ValueError(f"unknown KITTI split {split!r}; expected one of {sorted(_SPLIT_SCENES)}")
        if ground_truth not in _GROUND_TRUTH_KINDS:
            raise ValueError(f"unknown KITTI ground truth {ground_truth!r}; expected 'occ' or 'noc'")
        self.root = pathlib.Path(root)
        self.split = split
        self.ground_truth = ground_truth
        self._has_ground_truth = split != "test"
        self._folder = self.root / ("training" if self._has_ground_truth else "testing")
        for folder in self._required_folders():
            if not folder.is_dir():
                raise FileNotFoundError(errno.ENOENT, "KITTI 2015 folder not found", str(folder))
        self._scenes = _SPLIT_SCENES[split]
        self.names = [f"{scene:06d}_10" for scene in self._scenes]
        self.sample_keys = IMAGE_KEYS + (_GROUND_TRUTH_KEYS if self._has_ground_truth else ())

    def __len__(self):
        return len(self._scenes)

    def __getitem__(self, index):
        scene = self._scenes[operator.index(index)]
        sample = self._read_images(scene)
        if self._has_ground_truth:
            sample.update(self._read_ground_truth(scene, sample["left_t0"].shape[:2]))
        return sample

    def _required_folders(self):
        folders = list(_IMAGE_FOLDERS.values())
        if self._has_ground_truth:
            kind = self.ground_truth
            folders += [f"disp_{kind}_0", f"disp_{kind}_1", f"flow_{kind}", "obj_map"]
        return [self._folder / name for name in folders]

    def _read_images(self, scene):
        paths = image_paths(
            lambda camera, time: self._folder / _IMAGE_FOLDERS[camera] / f"{scene:06d}_{10 + time}.png"
        )
        images = {key: read_image(path) for key, path in paths.items()}
        grid = images["left_t0"].shape[:2]
        for key, path in paths.items():
            _check_grid(path, images[key], grid)
        return images

    def _read_ground_truth(self, scene, grid):
        kind = self.ground_truth
        name = f"{scene:06d}_10.png"
        flow_path = self._folder / f"flow_{kind}" / name
        d0_path = self._folder / f"disp_{kind}_0" / name
        d1_path = self._folder / f"disp_{kind}_1" / name
        object_path = self._folder / "obj_map" / name
        flow, flow_valid = read_kitti_flow(flow_path)
        d0, d0_valid = read_kitti_disparity(d0_path)
        d1, d1_valid = read_kitti_disparity(d1_path)
        object_map = _read_object_map(object_path)
        for path, array in ((flow_path, flow), (d0_path, d0), (d1_path, d1), (object_path, object_map)):
            _check_grid(path, array, grid)
        valid = np.stack([flow_valid, flow_valid, d0_valid, d1_valid], axis=-1).astype(np.float32)
        # The PNG encodings leave arbitrary numbers where the flag says unknown
        # (e.g. -512 px of flow); the sample contract wants 0 there.
        scene_flow = np.concatenate([flow, d0[..., None], d1[..., None]], axis=-1).astype(np.float32) * valid
        return {GT_SCENE_FLOW: scene_flow, GT_VALID: valid, GT_OBJECT_MAP: object_map}


def _read_object_map(path):
    """Read `obj_map/%06d_10.png` as float32 (height, width): 1 where the label is > 0."""
    labels = read_unchanged(path)
    if labels.ndim != 2:
        raise FormatError(f"{path}: expected a single-channel object map, got shape {labels.shape}")
    return (labels > 0).astype(np.float32)


def _check_grid(path, array, grid):
    """Raise FormatError naming `path` unless `array` is (height, width, ...) of `grid`."""
    if array.shape[:2] != tuple(grid):
        raise FormatError(f"{path}: size {array.shape[:2]} does not match the scene's images {tuple(grid)}")
