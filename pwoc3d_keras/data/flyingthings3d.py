"""FlyingThings3D (the scene-flow release), TRAIN part, split as the authors split it.

Layout under `root` (`L` the letter A, B or C, `NNNN` the sequence, `FFFF` the frame):

    frames_finalpass/TRAIN/L/NNNN/{left,right}/FFFF.png     (or frames_cleanpass)
    disparity/TRAIN/L/NNNN/left/FFFF.pfm
    disparity_change/TRAIN/L/NNNN/{into_future,into_past}/left/FFFF.pfm
    optical_flow/TRAIN/L/NNNN/into_future/left/OpticalFlowIntoFuture_FFFF_L.pfm
    optical_flow/TRAIN/L/NNNN/into_past/left/OpticalFlowIntoPast_FFFF_L.pfm

Each sequence has frames 6..15. A sample is the pair of frames (f, f+1) for
f = 6..14, nine per sequence, with the ground truth of both directions:

    scene_flow           u, v = flow into_future at f, d0 = disparity at f,
                         d1 = d0 + disparity_change into_future at f (the
                         release stores the change, not d1)
    scene_flow_backward  the same for (f+1 -> f) in left f+1's grid: flow
                         into_past at f+1, disparity at f+1, plus the
                         disparity change into_past at f+1

Whether a sample is used forwards or reversed (the authors' temporal
augmentation) is the training pipeline's choice. The authors instead count ten
samples per sequence, frame 15 always reversed (15 -> 14); here 15 -> 14 is the
backward ground truth of the pair (14, 15), so the same ordered pairs are
reachable, but an unaugmented "val" holds 9 rather than 10 samples per sequence.
"""

import collections.abc
import errno
import operator
import pathlib

import numpy as np

from pwoc3d_keras.contract import (
    BACKWARD_KEYS,
    FORWARD_KEYS,
    GT_SCENE_FLOW,
    GT_SCENE_FLOW_BACKWARD,
    GT_VALID,
    GT_VALID_BACKWARD,
    IMAGE_KEYS,
    image_paths,
)
from pwoc3d_keras.data.finite_scene_flow import finite_scene_flow
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.images import read_image
from pwoc3d_keras.io.pfm import read_pfm

LETTERS = ("A", "B", "C")
SEQUENCES_PER_LETTER = 750
# Sequences the authors leave out (reference doc), per letter.
LEFT_OUT_SEQUENCES = {
    "A": (12, 18, 60, 91, 96, 132, 169, 179, 186, 364, 398, 441, 456, 483, 518, 521, 653, 658, 676, 728),
    "B": (18, 53, 172, 189, 316, 400, 424, 459, 668),
    "C": (31, 80, 140, 260, 323, 398, 419, 651),
}
VALIDATION_SEQUENCES_PER_LETTER = 50
FIRST_FRAME, LAST_FRAME = 6, 15
SPLITS = ("train", "val", "all")
PASSES = ("finalpass", "cleanpass")
SAMPLE_KEYS = IMAGE_KEYS + FORWARD_KEYS + BACKWARD_KEYS


def split_sequences(split):
    """The (letter, sequence) pairs of `split`, letters A, B, C, sequences ascending.

    Per letter, the sequences 0..749 that are not left out are kept; the last
    50 of them validate ("val"), the others train ("train"); "all" is both.
    """
    if split not in SPLITS:
        raise ValueError(f"unknown FlyingThings3D split {split!r}; expected one of {SPLITS}")
    pairs = []
    for letter in LETTERS:
        kept = [n for n in range(SEQUENCES_PER_LETTER) if n not in LEFT_OUT_SEQUENCES[letter]]
        chosen = {
            "train": kept[:-VALIDATION_SEQUENCES_PER_LETTER],
            "val": kept[-VALIDATION_SEQUENCES_PER_LETTER:],
            "all": kept,
        }[split]
        pairs += [(letter, n) for n in chosen]
    return pairs


def split_samples(split, sequences=None):
    """The (letter, sequence, frame) of each sample of `split`; `frame` is the t0 frame, 6..14.

    `sequences`, an iterable of (letter, sequence), restricts the split to
    those of its sequences (for a partial download); ones outside the split are
    ignored.
    """
    pairs = split_sequences(split)
    if sequences is not None:
        wanted = {(letter, int(n)) for letter, n in sequences}
        pairs = [pair for pair in pairs if pair in wanted]
        if not pairs:
            raise ValueError(f"none of the given sequences belongs to the FlyingThings3D {split!r} split")
    return [(letter, n, frame) for letter, n in pairs for frame in range(FIRST_FRAME, LAST_FRAME)]


class FlyingThings3D(collections.abc.Sequence):
    """FlyingThings3D frame pairs of one split, loaded lazily.

    Args:
        root: the folder that holds `frames_<pass>/`, `disparity/`,
            `disparity_change/` and `optical_flow/`.
        split: "train", "val" or "all" (see `split_sequences`).
        pass_name: "finalpass" (rendered with blur and effects) or "cleanpass".
        sequences: optional (letter, sequence) pairs that restrict the split
            (see `split_samples`).

    A sample holds the four images, float32 (height, width, 3) RGB in [0, 1],
    and `scene_flow`, `valid`, `scene_flow_backward`, `valid_backward`, float32
    (height, width, 4): u, v, d0, d1 in pixels, 0 where not finite in the
    files, and 1 where that channel is finite. Names are like "A/0000/0006".

    Raises:
        ValueError: an unknown split or pass, or `sequences` outside the split.
        FileNotFoundError: a sequence folder of the split is missing (when
            built) or a file is missing (when a sample is read).
        FormatError: a file is malformed or its size does not match the images.
    """

    sample_keys = SAMPLE_KEYS

    def __init__(self, root, split="train", pass_name="finalpass", sequences=None):
        if pass_name not in PASSES:
            raise ValueError(f"unknown FlyingThings3D pass {pass_name!r}; expected one of {PASSES}")
        self.root = pathlib.Path(root)
        self.split = split
        self.pass_name = pass_name
        self._samples = split_samples(split, sequences)
        self._check_folders()
        self.names = [f"{letter}/{n:04d}/{frame:04d}" for letter, n, frame in self._samples]

    def __len__(self):
        return len(self._samples)

    def __getitem__(self, index):
        letter, n, frame = self._samples[operator.index(index)]
        sequence = pathlib.Path("TRAIN", letter, f"{n:04d}")
        images = self._read_images(sequence, frame)
        grid = images["left_t0"].shape[:2]
        scene_flow, valid = self._read_ground_truth(sequence, frame, "future", grid)
        backward, valid_backward = self._read_ground_truth(sequence, frame + 1, "past", grid)
        return {**images, GT_SCENE_FLOW: scene_flow, GT_VALID: valid,
                GT_SCENE_FLOW_BACKWARD: backward, GT_VALID_BACKWARD: valid_backward}

    def _check_folders(self):
        top = [f"frames_{self.pass_name}", "disparity", "disparity_change", "optical_flow"]
        per_sequence = [
            f"frames_{self.pass_name}/{{}}/left", f"frames_{self.pass_name}/{{}}/right", "disparity/{}/left",
            "disparity_change/{}/into_future/left", "disparity_change/{}/into_past/left",
            "optical_flow/{}/into_future/left", "optical_flow/{}/into_past/left",
        ]
        # The top-level folders first, so that a wrong root is reported as such
        # rather than as the first missing sequence.
        folders = [self.root / name for name in top]
        for letter, n in dict.fromkeys((letter, n) for letter, n, _ in self._samples):
            sequence = f"TRAIN/{letter}/{n:04d}"
            folders += [self.root / pattern.format(sequence) for pattern in per_sequence]
        for folder in folders:
            if not folder.is_dir():
                raise FileNotFoundError(errno.ENOENT, "FlyingThings3D folder not found", str(folder))

    def _read_images(self, sequence, frame):
        frames = self.root / f"frames_{self.pass_name}" / sequence
        paths = image_paths(lambda camera, time: frames / camera / f"{frame + time:04d}.png")
        images = {key: read_image(path) for key, path in paths.items()}
        for key, path in paths.items():
            _check_grid(path, images[key], images["left_t0"].shape[:2])
        return images

    def _read_ground_truth(self, sequence, frame, direction, grid):
        """Return (scene_flow, valid) of `frame` towards the `direction` ("future" or "past")."""
        flow_name = f"OpticalFlowInto{direction.capitalize()}_{frame:04d}_L.pfm"
        flow_path = self.root / "optical_flow" / sequence / f"into_{direction}" / "left" / flow_name
        disparity_path = self.root / "disparity" / sequence / "left" / f"{frame:04d}.pfm"
        change_path = self.root / "disparity_change" / sequence / f"into_{direction}" / "left" / f"{frame:04d}.pfm"
        flow = read_pfm(flow_path)
        if flow.ndim != 3:
            raise FormatError(f"{flow_path}: expected a 3-channel flow PFM, got shape {flow.shape}")
        disparity = read_pfm(disparity_path)
        change = read_pfm(change_path)
        for path, array in ((disparity_path, disparity), (change_path, change)):
            if array.ndim != 2:
                raise FormatError(f"{path}: expected a 1-channel disparity PFM, got shape {array.shape}")
        for path, array in ((flow_path, flow), (disparity_path, disparity), (change_path, change)):
            _check_grid(path, array, grid)
        # The third flow channel is 0 padding of the PFM colour layout.
        values = np.stack([flow[..., 0], flow[..., 1], disparity, disparity + change], axis=-1)
        return finite_scene_flow(values)


def _check_grid(path, array, grid):
    """Raise FormatError naming `path` unless `array` is (height, width, ...) of `grid`."""
    if array.shape[:2] != tuple(grid):
        raise FormatError(f"{path}: size {array.shape[:2]} does not match the sample's images {tuple(grid)}")
