"""The GPU check: parity with the authors' CPU outputs, seconds per frame and a training step, per backend.

For a machine with one GPU, in about five minutes. Each Keras backend runs in a
process of its own (Keras fixes its backend at import) and reports, for each
precision (float32, bfloat16, float16: Keras' float32, mixed_bfloat16 and
mixed_float16 policies):

- parity: the recipe fixture's full-model checkpoint (tests/fixtures/recipe,
  rebuilt from its NumPy recipe as the tests do) on its two scenes against the
  authors' outputs, which were computed on a CPU. In float32 the largest |difference| of
  any output relative to its largest |value| (the parity tests' bound, 1e-4);
  under the half types the largest |difference| of the scene flow in pixels
  (docs/precision.md's bounds, 0.3 px for bfloat16 and 0.04 px for float16);
- speed: the median seconds per 375x1242 frame (batch 1) over --runs frames
  after two warm-up frames, compiled as benchmarks/inference.py compiles;
and, in float32, one training row: `fit` steps of the full model (batch 2,
256x512 synthetic scenes, the synthetic recipe's loss and optimizer), the
first step, compilation included, and the median of the next three.

The first lines name the GPU (`nvidia-smi`) and the CPU. It runs on a CPU too
(slowly), which is how it was tried. The exit code is 1 if a parity bound is
missed, 0 otherwise.

Usage: python benchmarks/gpu_check.py [--backends tensorflow jax torch] [--runs 5]
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from inference import HEIGHT, WIDTH, _forward, _images, _model
from machine import describe

TESTS = pathlib.Path(__file__).resolve().parents[1] / "tests"
PRECISIONS = ("float32", "bfloat16", "float16")
# float32: relative to the reference's largest |value|; half types: pixels of scene flow.
BOUNDS = {"float32": 1e-4, "bfloat16": 0.3, "float16": 0.04}
TRAINING_SIZE, TRAINING_BATCH, TRAINING_STEPS = (256, 512), 2, 4


def _gpu_name():
    try:
        result = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total", "--format=csv,noheader"],
                                capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return "none found (nvidia-smi missing)"
    return result.stdout.strip() or f"none found ({result.stderr.strip()})"


def _parity(precision, folder):
    """Largest error of the recipe fixture's outputs under `precision` (see the module docstring)."""
    sys.path.insert(0, str(TESTS / "models"))
    import numpy as np
    from recipe import SCENES, VARIANTS, reference_outputs, relative_error, scene_images, write_recipe_checkpoint

    from pwoc3d_keras.constants import PRECISIONS as POLICIES
    from pwoc3d_keras.contract import MULTISCALE_KEYS, PRED_SCENE_FLOW
    from pwoc3d_keras.models import load_pwoc3d

    reference = reference_outputs()
    worst = 0.0
    variant = "occ"
    prefix = write_recipe_checkpoint(os.path.join(folder, f"pwoc3d-{variant}"), variant)
    model = load_pwoc3d(prefix, dtype_policy=POLICIES[precision])
    assert model.pwoc3d_config.variant == VARIANTS[variant] == "full"
    for scene in SCENES:
        outputs = model.predict(scene_images(scene), verbose=0)
        flow, expected = outputs[PRED_SCENE_FLOW][0], reference[f"{variant}_{scene}_prediction"]
        if precision != "float32":
            worst = max(worst, float(np.abs(flow - expected).max()))
            continue
        worst = max(worst, relative_error(flow, expected))
        for key in MULTISCALE_KEYS:
            worst = max(worst, relative_error(outputs[key][0], reference[f"{variant}_{scene}_{key.replace('_', '')}"]))
    return worst


def _seconds_per_frame(backend, precision, runs):
    import keras

    forward = _forward(_model(None, "full", precision), backend)
    images = _images()
    times = []
    for _ in range(runs + 2):
        start = time.perf_counter()
        keras.ops.convert_to_numpy(forward(images))
        times.append(time.perf_counter() - start)
    return statistics.median(times[2:])


def _training_step(precision):
    """(first step s, median s of the next steps) of `fit` on synthetic scenes."""
    import keras

    from pwoc3d_keras.constants import PRECISIONS as POLICIES
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources
    from pwoc3d_keras.training.trainer import build_datasets, build_model, compile_for_recipe

    recipe = get_recipe("synthetic", frame_size=TRAINING_SIZE, synthetic_size=(8, 2), batch_size=TRAINING_BATCH,
                        crop_size=None)
    train_source, val_source = recipe_sources(recipe, None, seed=0)
    model = build_model("full", recipe.mean_pixel, dtype_policy=POLICIES[precision])
    compile_for_recipe(model, recipe, steps_per_epoch=TRAINING_STEPS)
    batches, _ = build_datasets(recipe, train_source, val_source, list(model.output))

    class StepTimes(keras.callbacks.Callback):
        def on_train_batch_begin(self, batch, logs=None):
            self.start = time.perf_counter()

        def on_train_batch_end(self, batch, logs=None):
            times.append(time.perf_counter() - self.start)

    times = []
    model.fit(batches, epochs=1, steps_per_epoch=TRAINING_STEPS, verbose=0, callbacks=[StepTimes()])
    return times[0], statistics.median(times[1:])


def measure(backend, runs, folder):
    """One backend (this process's): a JSON line per precision, then one of the training step."""
    import keras

    devices = ",".join(keras.distribution.list_devices())
    for precision in PRECISIONS:
        row = {"precision": precision, "devices": devices, "parity": _parity(precision, folder),
               "s/frame": _seconds_per_frame(backend, precision, runs)}
        print(json.dumps(row), flush=True)
    first, median = _training_step("float32")
    print(json.dumps({"training": True, "devices": devices, "first step s": first, "s/step": median}), flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--runs", type=int, default=5, help="timed frames per backend and precision (default 5)")
    parser.add_argument("--measure", nargs=2, metavar=("BACKEND", "FOLDER"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        measure(args.measure[0], args.runs, args.measure[1])
        return 0
    print(describe())
    print(f"GPU: {_gpu_name()}")
    print(f"parity: recipe fixture vs the authors' CPU outputs (float32: relative, bound {BOUNDS['float32']:g}; "
          f"half types: scene flow px, bounds {BOUNDS['bfloat16']:g} / {BOUNDS['float16']:g})")
    print(f"speed: {HEIGHT}x{WIDTH} frame, batch 1, median of {args.runs}; training (float32): full model, batch "
          f"{TRAINING_BATCH}, {TRAINING_SIZE[0]}x{TRAINING_SIZE[1]}, first step and median of {TRAINING_STEPS - 1}")
    print(f"{'backend':<11} {'precision':<9} {'devices':<16} {'parity':>9} {'bound':>7} {'s/frame':>8}")
    missed = False
    for backend in args.backends:
        with tempfile.TemporaryDirectory() as folder, tempfile.TemporaryFile("w+") as errors:
            # stderr to a file: TensorFlow's logs would fill a pipe that nobody reads until the end.
            child = subprocess.Popen([sys.executable, __file__, "--runs", str(args.runs), "--measure", backend, folder],
                                     env={**os.environ, "KERAS_BACKEND": backend}, stdout=subprocess.PIPE,
                                     stderr=errors, text=True)
            for line in child.stdout:
                if not line.startswith("{"):
                    continue
                row = json.loads(line)
                if row.get("training"):
                    print(f"{backend:<11} training: first step {row['first step s']:.1f} s, then "
                          f"{row['s/step']:.3f} s/step ({row['devices']})", flush=True)
                    continue
                bound = BOUNDS[row["precision"]]
                missed |= row["parity"] > bound
                print(f"{backend:<11} {row['precision']:<9} {row['devices'][:16]:<16} {row['parity']:>9.2e} "
                      f"{bound:>7g} {row['s/frame']:>8.3f}", flush=True)
            if child.wait() != 0:
                missed = True
                errors.seek(0)
                print(f"{backend}: failed (exit {child.returncode}):\n{errors.read()[-2000:]}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
