"""The recipe fixture: synthetic-scene inputs, a checkpoint rebuilt from a NumPy recipe, reference outputs.

The checkpoint is not stored; `recipe_tensors` rebuilds it bit for bit from
`keys.json` and a seed. Its estimator heads are scaled so that every level
warps by pixels (a random initialisation predicts ~0.4 px, too little for
the outputs to depend on the warps). `reference.npz` holds what the authors'
implementation computes with it; docs/reference.md ("The recipe fixture")
states the recipe.
"""

import json
import pathlib

import numpy as np

from authors_checkpoint import SUFFIX, write_checkpoint
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.io.images import read_image
from pwoc3d_keras.models.checkpoint import MEAN_PIXEL_KEY

RECIPE = pathlib.Path(__file__).resolve().parents[1] / "fixtures" / "recipe"
# Checkpoint variant of the recipe -> the PWOC3DConfig variant it loads as.
VARIANTS = {"occ": "full", "noocc": "fpn"}
SCENES = ("scene192x320", "scene200x333")
# Channels of the estimators' first convolution that hold the cost volumes (9 + 81 + 81).
COST_VOLUME_CHANNELS = 171


def keys(variant):
    """Checkpoint key -> shape (tuple), without the mean pixel, as the authors' code writes them."""
    listed = json.loads((RECIPE / "keys.json").read_text())[variant]
    return {key: tuple(shape) for key, shape in listed.items()}


def recipe_settings():
    """reference.json: the mean pixel and, per variant, the seed."""
    return json.loads((RECIPE / "reference.json").read_text())


def _scale_estimators(tensors):
    """Scale the scene flow estimators so that the warps of every level move by pixels.

    Level 6 - I's estimator: cost-volume inputs x300, its estimate x10, and
    above level 2 the up-sampled estimate's bias x 60 * 2**(5 - I) / 20
    (up to ~3 px of shift at the next level).
    """
    for index in range(5):
        layer = f"sceneflow_estimators/{index}/layer_with_weights-"
        tensors[f"{layer}0/kernel{SUFFIX}"][:, :, :COST_VOLUME_CHANNELS, :] *= 300
        tensors[f"{layer}5/kernel{SUFFIX}"] *= 10
        if index < 4:
            tensors[f"{layer}6/bias{SUFFIX}"] *= np.float32(60 * 2 ** (5 - index) / 20)


def recipe_tensors(variant):
    """The recipe checkpoint of `variant` ("occ" or "noocc"): key -> float32 array.

    Keys in sorted order draw from one `default_rng(seed)`: kernels standard
    normal / sqrt(kernel height * width * input channels), biases U(-0.05, 0.05).
    """
    settings = recipe_settings()
    rng = np.random.default_rng(settings["variants"][variant]["seed"])
    tensors = {}
    for key, shape in sorted(keys(variant).items()):
        if "/kernel/" in key:
            tensors[key] = rng.standard_normal(shape, dtype=np.float32) / np.float32(np.sqrt(np.prod(shape[:3])))
        else:
            assert "/bias/" in key, key
            tensors[key] = rng.uniform(-0.05, 0.05, size=shape).astype(np.float32)
    _scale_estimators(tensors)
    tensors[MEAN_PIXEL_KEY] = np.asarray(settings["mean_pixel"], np.float32)
    return tensors


def write_recipe_checkpoint(prefix, variant):
    """Write the recipe checkpoint of `variant` in the authors' format at `prefix`; returns the prefix."""
    return write_checkpoint(prefix, recipe_tensors(variant))


def scene_images(scene):
    """The scene's four PNGs as a batch of one, keyed by IMAGE_KEYS (PNG / 255)."""
    return {key: read_image(RECIPE / "inputs" / scene / f"{key}.png")[None] for key in IMAGE_KEYS}


def reference_outputs():
    """`{variant}_{scene}_prediction` (H, W, 4) pixels and `..._level6` ... `_level2` (/20 units)."""
    with np.load(RECIPE / "reference.npz") as arrays:
        return dict(arrays)


def relative_error(actual, expected):
    """max |actual - expected| / max |expected|, the fidelity measure (bound 1e-4)."""
    return float(np.abs(np.asarray(actual) - expected).max() / np.abs(expected).max())
