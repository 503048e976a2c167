"""A run folder knows its settings: `settings.json`, written when the run starts.

Resuming a run resumes its backup, which only fits the network, optimizer
and data it was made with. So the settings below are written when a run
starts, and a rerun into the same folder with any of them changed stops
before it touches anything, naming each change and the two ways on. The
epochs and the time budget are not among them: a finished run may be
extended, and a stopped one given more time.
"""

import json
import os

from pwoc3d_keras.errors import FormatError, PWOC3DError
from pwoc3d_keras.io.atomic import atomic_open
from pwoc3d_keras.training.recipes import SELF_SUPERVISED_LOSS

SETTINGS_FILE = "settings.json"

# Each setting and the flag of `pwoc3d train` (or argument of `train`) that sets it.
FLAGS = {
    "recipe": "--recipe",
    "variant": "--variant",
    "staged": "--staged / --no-staged",
    "batch_size": "--batch-size",
    "crop_size": "the recipe's crop_size",
    "loss": "--loss",
    "occlusion_loss": "--occlusion-loss",
    "visibility": "--visibility",
    "precision": "--precision",
    "distribute": "--distribute",
    "replicas": "the devices of --distribute",
    "width": "train(width=...)",
}


def run_settings(recipe, variant, staged, dtype_policy, distribution, width):
    """The settings of a run, as `settings.json` holds them (JSON types only)."""
    return {
        "recipe": recipe.name,
        "variant": variant,
        "staged": bool(staged),
        "batch_size": recipe.batch_size,
        "crop_size": list(recipe.crop_size) if recipe.crop_size else None,
        "loss": recipe.loss,
        # None rather than 0, so that the folders of runs from before the flag resume.
        "occlusion_loss": recipe.occlusion_loss_weight or None,
        # Only the self-supervised loss has one; None elsewhere, as for the folders of earlier runs.
        "visibility": recipe.visibility if recipe.loss == SELF_SUPERVISED_LOSS else None,
        "precision": dtype_policy,
        "distribute": distribution.name,
        "replicas": distribution.replicas,
        "width": width,
    }


def check_run_settings(output_dir, settings, write=True):
    """Refuse to resume `output_dir` with other `settings`; write them where the folder has none yet.

    `write=False` (the processes of a distributed run other than the chief)
    only compares.

    A folder of an earlier version, with a backup but no settings file, gets
    these settings: its backup is still checked when it is restored.
    Raises PWOC3DError naming every changed setting, its flag, the stored and
    the new value; FormatError for a settings file that is not readable.
    """
    path = os.path.join(output_dir, SETTINGS_FILE)
    if os.path.exists(path):
        try:
            with open(path) as f:
                stored = json.load(f)
        except (OSError, ValueError) as error:
            raise FormatError(f"{path} is not a readable settings file: {error}; restore it, or delete "
                              f"{output_dir} to start the run again") from error
        changed = [f"{FLAGS.get(key, key)}: {stored.get(key)!r} then, {value!r} now"
                   for key, value in settings.items() if stored.get(key) != value]
        if changed:
            raise PWOC3DError(
                f"{output_dir} holds a run started with other settings ({'; '.join(changed)}). To resume it, "
                f"rerun with its settings; to train with the new ones, give another output folder "
                f"(--output). Nothing was changed in {output_dir}."
            )
        return
    if not write:
        return
    os.makedirs(output_dir, exist_ok=True)
    with atomic_open(path, "w") as f:
        json.dump(settings, f, indent=2, sort_keys=True)
        f.write("\n")
