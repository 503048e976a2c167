"""A KITTI 2015 scene flow benchmark submission folder.

For a frame NAME (like "000000_10") and a float `(height, width, 4)` scene
flow u, v, d0, d1 in pixels, writes the benchmark's tree:

    root/disp_0/NAME.png   d0, KITTI disparity PNG
    root/disp_1/NAME.png   d1, KITTI disparity PNG
    root/flow/NAME.png     u, v, KITTI flow PNG

The benchmark scores dense results, so every pixel is written valid. A
disparity PNG cannot hold a valid value <= 0 (stored 0 means invalid), so
disparities are raised to at least 1/256 px, the smallest storable one.
Beyond the encodings' ranges, values are clipped: disparity to 65535/256 px,
flow to [-512, 511.98] px.
"""

import os

import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.kitti_png import DISPARITY_SCALE, write_kitti_disparity, write_kitti_flow

MIN_DISPARITY = 1.0 / DISPARITY_SCALE


def write_kitti_submission(root, name, scene_flow):
    """Write `scene_flow` (float `(height, width, 4)`, finite) as frame `name` of a submission under `root`.

    Each of the three files is written atomically. Raises `FormatError`
    naming the frame on a bad shape, dtype or non-finite value, and on a
    `name` that is not a plain file stem.
    """
    scene_flow = np.asarray(scene_flow)
    if scene_flow.ndim != 3 or scene_flow.shape[2] != 4 or 0 in scene_flow.shape:
        raise FormatError(f"KITTI submission {name!r}: expected shape (height, width, 4), got {scene_flow.shape}")
    if not np.issubdtype(scene_flow.dtype, np.floating):
        raise FormatError(f"KITTI submission {name!r}: expected a floating-point array, got dtype {scene_flow.dtype}")
    if not np.all(np.isfinite(scene_flow)):
        raise FormatError(f"KITTI submission {name!r}: scene flow has non-finite values")
    separators = {os.sep, "/"} | ({os.altsep} if os.altsep else set())
    if name in ("", ".", "..") or any(s in name for s in separators):
        raise FormatError(f"KITTI submission: frame name {name!r} must be a plain file stem like '000000_10'")

    dense = np.ones(scene_flow.shape[:2], dtype=bool)
    root = os.fspath(root)
    file_name = f"{name}.png"
    for folder, channel in (("disp_0", 2), ("disp_1", 3)):
        disparity = np.maximum(scene_flow[..., channel], MIN_DISPARITY)
        write_kitti_disparity(os.path.join(root, folder, file_name), disparity, dense)
    write_kitti_flow(os.path.join(root, "flow", file_name), scene_flow[..., :2], dense)
