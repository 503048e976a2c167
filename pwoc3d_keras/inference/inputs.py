"""Find the image quadruples that a user points `pwoc3d predict` at, and check them before any work.

Three layouts are understood:

- four image files, in the order left t, right t, left t+1, right t+1; the
  sample is named after the left t file;
- a KITTI 2015 folder, `training/` or `testing/` (or the KITTI root holding
  exactly one of them), with `image_2/` (left) and `image_3/` (right) frames
  `NNNNNN_10.png` (t) and `NNNNNN_11.png` (t+1); samples are named
  `NNNNNN_10` as the benchmark wants them;
- a stereo sequence: a folder with `left/` and `right/` holding equally named
  frames; frames are sorted by name, digit runs compared as numbers
  (`frame2` before `frame10`), and each pair of consecutive frames t, t+1 is a
  sample named after frame t. A KITTI raw drive (`image_02/` and `image_03/`,
  the rectified colour cameras, each with its frames in `data/`) is read the
  same way.

Training reads a folder of such sequences too (`sequence_collection_samples`).

Every function here only reads; nothing is written.
"""

import errno
import os
import pathlib
import re
from collections.abc import Sequence
from typing import NamedTuple

from pwoc3d_keras.constants import SIZE_MULTIPLE
from pwoc3d_keras.contract import IMAGE_KEYS, image_paths
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.io.images import read_image

_KITTI_SPLITS = ("training", "testing")
_KITTI_FRAME = re.compile(r"^(\d{6})_10\.png$")
_KITTI_IMAGE_FOLDERS = {"left": "image_2", "right": "image_3"}
# KITTI raw's rectified colour cameras, left and right.
_KITTI_RAW_FOLDERS = ("image_02", "image_03")


class SampleFiles(NamedTuple):
    """One quadruple on disk: its output name and the path of each image, keyed by IMAGE_KEYS."""

    name: str
    paths: dict


def discover_samples(inputs):
    """The samples of `inputs`: four image paths, or one folder of a known layout (module docstring).

    Returns a list of `SampleFiles`, in order. Raises FileNotFoundError for
    a missing path and PWOC3DError for a folder of no known layout or an
    incomplete one (naming the folder and the missing frames).
    """
    inputs = [pathlib.Path(path) for path in inputs]
    for path in inputs:
        if not path.exists():
            raise FileNotFoundError(errno.ENOENT, "no such input", str(path))
    if len(inputs) == 4 and not any(path.is_dir() for path in inputs):
        return [SampleFiles(inputs[0].stem, dict(zip(IMAGE_KEYS, inputs)))]
    if len(inputs) == 1 and inputs[0].is_dir():
        return _folder_samples(inputs[0])
    raise PWOC3DError(
        f"expected four image files (left_t0 right_t0 left_t1 right_t1) or one folder, "
        f"got {len(inputs)} path(s): {' '.join(map(str, inputs))}"
    )


def check_samples(samples):
    """Decode every image of `samples` once and check each quadruple; return their `(height, width)`.

    Raises FileNotFoundError or FormatError naming a missing or undecodable
    file, and PWOC3DError naming the sample, files and shapes when the four
    images differ in size or are smaller than `constants.SIZE_MULTIPLE`.
    """
    shapes = {}
    sizes = []
    for sample in samples:
        for path in sample.paths.values():
            if path not in shapes:
                shapes[path] = read_image(path).shape[:2]
        sample_shapes = {key: shapes[path] for key, path in sample.paths.items()}
        if len(set(sample_shapes.values())) > 1:
            listing = ", ".join(f"{key} {sample.paths[key]} {shape}" for key, shape in sample_shapes.items())
            raise PWOC3DError(f"sample {sample.name}: the four images differ in size: {listing}")
        height, width = sample_shapes[IMAGE_KEYS[0]]
        if height < SIZE_MULTIPLE or width < SIZE_MULTIPLE:
            raise PWOC3DError(
                f"sample {sample.name}: images of {height}x{width} pixels ({sample.paths[IMAGE_KEYS[0]]}); "
                f"PWOC-3D needs at least {SIZE_MULTIPLE}x{SIZE_MULTIPLE}"
            )
        sizes.append((height, width))
    return sizes


def read_sample(sample):
    """The four images of a `SampleFiles`: a dict keyed by IMAGE_KEYS of float32 RGB `(height, width, 3)`."""
    return {key: read_image(path) for key, path in sample.paths.items()}


class ImageSamples(Sequence):
    """The images of a list of `SampleFiles`, read when indexed (a sequence of sample dicts, images only)."""

    sample_keys = IMAGE_KEYS

    def __init__(self, samples):
        self.samples = list(samples)
        self.names = [sample.name for sample in self.samples]

    def __len__(self):
        return len(self.samples)

    def __getitem__(self, index):
        return read_sample(self.samples[index])


def sequence_collection_samples(root):
    """The samples of a stereo sequence folder, or of every sequence folder directly inside `root`.

    A sequence is a folder of a layout `discover_samples` reads (module
    docstring). When `root` is none, each of its subfolders that is one
    contributes its samples, named "subfolder/frame", the subfolders in
    natural order (a KITTI raw date folder holds its drives so). Raises
    FileNotFoundError for a missing `root`, PWOC3DError when no sequence is found.
    """
    root = pathlib.Path(root)
    if not root.is_dir():
        raise FileNotFoundError(errno.ENOENT, "sequence folder not found", str(root))
    if _layout(root) is not None:
        return _folder_samples(root)
    samples = []
    for folder in sorted((path for path in root.iterdir() if path.is_dir() and not path.name.startswith(".")),
                         key=lambda path: _natural_key(path.name)):
        if _layout(folder) is not None:
            samples += [SampleFiles(f"{folder.name}/{sample.name}", sample.paths) for sample in _folder_samples(folder)]
    if not samples:
        raise PWOC3DError(
            f"{root}: no stereo sequence; expected left/ and right/ (or KITTI image_2/ and image_3/, or KITTI raw "
            f"image_02/ and image_03/) in it or in its subfolders"
        )
    return samples


def _layout(folder):
    """The layout `folder` is, by the subfolders it holds: "kitti", "kitti_raw", "sequence", or None."""
    if (folder / "image_2").is_dir() or (folder / "image_3").is_dir():
        return "kitti"
    if (folder / "image_02").is_dir() or (folder / "image_03").is_dir():
        return "kitti_raw"
    if (folder / "left").is_dir() or (folder / "right").is_dir():
        return "sequence"
    return None


def _folder_samples(folder):
    layout = _layout(folder)
    if layout == "kitti":
        return _kitti_samples(folder)
    if layout == "kitti_raw":
        return _sequence_samples(folder, *(_kitti_raw_frames(folder / side) for side in _KITTI_RAW_FOLDERS))
    if layout == "sequence":
        return _sequence_samples(folder, folder / "left", folder / "right")
    splits = [folder / split for split in _KITTI_SPLITS if (folder / split / "image_2").is_dir()]
    if len(splits) == 1:
        return _kitti_samples(splits[0])
    if splits:
        raise PWOC3DError(f"{folder} holds both KITTI splits; pass {splits[0]} or {splits[1]}")
    raise PWOC3DError(
        f"{folder}: no known layout; expected KITTI image_2/ and image_3/ (or training/ or testing/ "
        f"holding them), a sequence with left/ and right/, or a KITTI raw drive with image_02/ and image_03/"
    )


def _kitti_samples(folder):
    for side in _KITTI_IMAGE_FOLDERS.values():
        if not (folder / side).is_dir():
            raise FileNotFoundError(errno.ENOENT, "KITTI folder not found", str(folder / side))
    frames = sorted(match.group(1) for path in (folder / "image_2").iterdir()
                    if (match := _KITTI_FRAME.match(path.name)))
    if not frames:
        raise PWOC3DError(f"{folder / 'image_2'}: no KITTI frames NNNNNN_10.png")
    samples = []
    for frame in frames:
        paths = image_paths(
            lambda camera, time: folder / _KITTI_IMAGE_FOLDERS[camera] / f"{frame}_{10 + time}.png"
        )
        missing = [_why_unreadable(path) for path in paths.values() if not path.is_file()]
        if missing:
            raise PWOC3DError(f"KITTI frame {frame}_10 is incomplete: {'; '.join(missing)}")
        samples.append(SampleFiles(f"{frame}_10", paths))
    return samples


def _kitti_raw_frames(side):
    """The folder of a KITTI raw camera's frames: `side/data` as KITTI ships it, else `side` itself."""
    return side / "data" if (side / "data").is_dir() else side


def _sequence_samples(folder, left_folder, right_folder):
    left, right = _frame_names(left_folder), _frame_names(right_folder)
    left_name, right_name = (path.relative_to(folder).as_posix() + "/" for path in (left_folder, right_folder))
    if left != right:
        only_left, only_right = sorted(set(left) - set(right)), sorted(set(right) - set(left))
        raise PWOC3DError(
            f"{folder}: {left_name} and {right_name} must hold equally named frames; only in {left_name}: "
            f"{only_left or 'none'}, only in {right_name}: {only_right or 'none'}"
        )
    if len(left) < 2:
        raise PWOC3DError(f"{folder}: a sequence needs at least two frames, found {len(left)}")
    cameras = {"left": left_folder, "right": right_folder}
    samples = []
    for frame_t0, frame_t1 in zip(left, left[1:]):
        paths = image_paths(lambda camera, time: cameras[camera] / (frame_t0, frame_t1)[time])
        samples.append(SampleFiles(pathlib.Path(frame_t0).stem, paths))
    return samples


def _why_unreadable(path):
    """What keeps `path` from being read as a frame: a missing file, a symlink loop or a broken symlink."""
    if path.is_symlink():
        try:
            path.resolve(strict=True)
        except FileNotFoundError:
            return f"{path} is a symlink to {os.readlink(path)}, which does not exist"
        except (OSError, RuntimeError):
            # RuntimeError: Python before 3.13 reports a loop so.
            return f"{path} is a symlink loop"
    if path.exists():
        return f"{path} is not a file"
    return f"missing {path}"


def _frame_names(folder):
    """Names of the visible files in `folder`, in natural order.

    A visible entry that is a symlink but no readable file (a loop, a
    broken link) is an error naming it, never a frame dropped silently.
    """
    if not folder.is_dir():
        raise FileNotFoundError(errno.ENOENT, "sequence folder not found", str(folder))
    names = []
    for path in folder.iterdir():
        if path.name.startswith("."):
            continue
        if path.is_file():
            names.append(path.name)
        elif path.is_symlink():
            raise PWOC3DError(f"{folder}: frame {path.name} cannot be read: {_why_unreadable(path)}")
    return sorted(names, key=_natural_key)


def _natural_key(name):
    return [(0, int(part), "") if part.isdigit() else (1, 0, part) for part in re.split(r"(\d+)", name) if part]
