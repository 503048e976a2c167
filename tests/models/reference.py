"""The authors' reference fixture: inputs, checkpoint and expected outputs."""

import numpy as np

from pwoc3d_keras.constants import IMAGE_KEYS
from pwoc3d_keras.io.images import read_image

# File stems of the KITTI frame quadruple, in IMAGE_KEYS order.
FRAME_FILES = ("il1", "ir1", "il2", "ir2")
# The crops of official_reference_outputs.npz: (rows, columns).
CROPS = {
    "crop192x320": (slice(100, 292), slice(400, 720)),
    "crop150x300": (slice(120, 270), slice(500, 800)),
}


def checkpoint_prefix(fixtures_dir):
    return str(fixtures_dir / "official" / "checkpoint" / "pwoc3d-random")


def reference_outputs(fixtures_dir):
    return dict(np.load(fixtures_dir / "official" / "official_reference_outputs.npz"))


def frame(fixtures_dir, rows=slice(None), columns=slice(None)):
    """The KITTI frame as a batch of one, keyed by IMAGE_KEYS (images / 255)."""
    return {
        key: read_image(fixtures_dir / "kitti_sample" / f"{stem}.png")[None, rows, columns]
        for key, stem in zip(IMAGE_KEYS, FRAME_FILES)
    }


def relative_error(actual, expected):
    """max |actual - expected| / max |expected|, the fidelity measure of the issue."""
    return float(np.abs(np.asarray(actual) - expected).max() / np.abs(expected).max())
