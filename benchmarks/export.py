"""Seconds per 375x1242 frame of PWOC-3D in Keras (each backend), as a SavedModel and in onnxruntime.

Batch 1, float32 (and the int8 ONNX export, `--quantize int8`; with
--bfloat16, Keras on TensorFlow under `mixed_bfloat16` too), median of
--runs frames after one warm-up frame in each of --rounds rounds. Every
measurement runs in its own process (Keras fixes its backend at import; the
SavedModel is loaded with TensorFlow alone, the ONNX files with onnxruntime
alone), the rows one after the other and the rounds interleaved (every row
once, then every row again), so that a slow spell of the machine hits all
rows alike. Keras runs as each backend compiles it: a `tf.function` for
TensorFlow, `jax.jit` of the stateless call for JAX, eager `inference_mode`
for PyTorch. The first line names the machine.

With --authors-code, one more row times the authors' own TensorFlow 2 network
on the same frame, interleaved with ours, in the Python of an environment
that runs their code (--authors-python; `authors_network.py` says how to
make one).

Usage: python benchmarks/export.py [--runs 5] [--rounds 2] [--weights CHECKPOINT_OR_FILE]
       [--authors-code CHECKOUT --authors-python PYTHON] [--bfloat16]
The weights default to a randomly initialised full model; the frame is a
quadruple rendered by the built-in synthetic scenes. benchmarks/int8_accuracy.py
gives the int8 export's accuracy.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from machine import describe

IMAGE_NAMES = ("left_t0", "right_t0", "left_t1", "right_t1")
HEIGHT, WIDTH = 375, 1242


def _images():
    """One synthetic quadruple of the KITTI size, batch 1 (NumPy)."""
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    sample = SyntheticScenes(1, HEIGHT, WIDTH)[0]
    return {name: sample[name][None] for name in IMAGE_NAMES}


def _keras_forward(weights, dtype_policy):
    """The backend's compiled forward function of the model, returning NumPy."""
    import keras

    from pwoc3d_keras.models import load_pwoc3d

    model = load_pwoc3d(weights, dtype_policy=dtype_policy)
    backend = keras.backend.backend()
    if backend == "jax":
        import jax

        state = ([v.value for v in model.trainable_variables],
                 [v.value for v in model.non_trainable_variables])
        run = jax.jit(lambda x: model.stateless_call(*state, x, training=False)[0]["scene_flow"])
    elif backend == "tensorflow":
        import tensorflow as tf

        run = tf.function(lambda x: model(x, training=False)["scene_flow"])
    else:
        import torch

        def run(x):
            with torch.inference_mode():
                return model(x, training=False)["scene_flow"]

    def forward(images):
        tensors = {k: keras.ops.convert_to_tensor(v) for k, v in images.items()}
        return keras.ops.convert_to_numpy(run(tensors))

    return forward


def _saved_model_forward(folder):
    import tensorflow as tf

    serve = tf.saved_model.load(folder).signatures["serving_default"]
    return lambda images: serve(**{k: tf.constant(v) for k, v in images.items()})["scene_flow"].numpy()


def _onnx_forward(path):
    import onnxruntime

    session = onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
    return lambda images: session.run(["scene_flow"], images)[0]


def _measure(kind, target, runs, dtype_policy):
    """Runs in the child: one JSON line with the first and the median frame time."""
    images = _images()
    if kind == "keras":
        forward = _keras_forward(target, dtype_policy)
    else:
        forward = {"saved_model": _saved_model_forward, "onnx": _onnx_forward}[kind](target)
    start = time.perf_counter()
    forward(images)
    first = time.perf_counter() - start
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        forward(images)
        times.append(time.perf_counter() - start)
    print(json.dumps({"first_s": first, "times_s": times}))


def _child(kind, target, runs, backend="tensorflow", dtype_policy="float32"):
    env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "2"}
    command = [sys.executable, __file__, "--measure", kind, target, "--runs", str(runs),
               "--dtype-policy", dtype_policy]
    if kind == "authors":
        # Their network runs in their own environment, on Keras 2.
        checkout, python, images = target
        env["TF_USE_LEGACY_KERAS"] = "1"
        command = [python, os.path.join(os.path.dirname(os.path.abspath(__file__)), "authors_network.py"),
                   checkout, images, "--runs", str(runs)]
    result = subprocess.run(command, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        return None, result.stderr.strip().splitlines()[-1]
    return json.loads(result.stdout.strip().splitlines()[-1]), None


def _export(weights, folder):
    """Export the SavedModel and the float32 and int8 ONNX files; returns their paths and export seconds."""
    os.environ["KERAS_BACKEND"] = "tensorflow"
    from pwoc3d_keras.export import export_pwoc3d

    paths, seconds = {}, {}
    for key, format, quantize, name in (("saved_model", "saved_model", None, "saved_model"),
                                        ("onnx", "onnx", None, "pwoc3d.onnx"),
                                        ("onnx int8", "onnx", "int8", "pwoc3d-int8.onnx")):
        start = time.perf_counter()
        paths[key] = export_pwoc3d(weights, os.path.join(folder, name), format=format, quantize=quantize,
                                   verbose=False)
        seconds[key] = time.perf_counter() - start
    return paths, seconds


def _default_weights(folder):
    os.environ["KERAS_BACKEND"] = "tensorflow"
    from pwoc3d_keras.models import PWOC3D

    path = os.path.join(folder, "random.keras")
    PWOC3D().save(path)
    return path


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed frames per row and round after one warm-up (default 5)")
    parser.add_argument("--rounds", type=int, default=2, help="times every row runs, interleaved (default 2)")
    parser.add_argument("--weights", default=None,
                        help="anything load_pwoc3d reads (default: random init)")
    parser.add_argument("--authors-code", metavar="CHECKOUT",
                        help="also time the authors' network from this checkout of github.com/dfki-av/pwoc-3d")
    parser.add_argument("--authors-python", default=sys.executable, metavar="PYTHON",
                        help="the Python of an environment that runs their code (default: this one)")
    parser.add_argument("--bfloat16", action="store_true",
                        help="also time Keras on TensorFlow under mixed_bfloat16 (pays on CPUs with "
                             "AVX512_BF16 or AMX; the machine line lists them)")
    parser.add_argument("--measure", nargs=2, metavar=("KIND", "TARGET"), help=argparse.SUPPRESS)
    parser.add_argument("--dtype-policy", default="float32", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return _measure(*args.measure, args.runs, args.dtype_policy)

    with tempfile.TemporaryDirectory(prefix="pwoc3d-bench-") as folder:
        weights = args.weights or _default_weights(folder)
        paths, export_s = _export(weights, folder)
        # (label, kind, target, backend, export seconds, dtype policy)
        rows = [(f"keras ({b})", "keras", weights, b, None, "float32") for b in ("tensorflow", "jax", "torch")]
        if args.bfloat16:
            rows.append(("keras (tensorflow, mixed_bfloat16)", "keras", weights, "tensorflow", None,
                         "mixed_bfloat16"))
        rows += [("saved_model (tf.saved_model.load)", "saved_model", paths["saved_model"], "tensorflow",
                  export_s["saved_model"], "float32"),
                 ("onnxruntime (CPU)", "onnx", paths["onnx"], "tensorflow", export_s["onnx"], "float32"),
                 ("onnxruntime int8 (CPU)", "onnx", paths["onnx int8"], "tensorflow", export_s["onnx int8"],
                  "float32")]
        if args.authors_code:
            import numpy as np

            images = os.path.join(folder, "images.npz")
            np.savez(images, **_images())
            rows.insert(0, ("the authors' code (tf_keras)", "authors",
                            (args.authors_code, args.authors_python, images), "tensorflow", None, "float32"))
        times = {label: [] for label, *_ in rows}
        first, errors = {}, {}
        for _ in range(args.rounds):
            for label, kind, target, backend, _, dtype_policy in rows:
                result, error = _child(kind, target, args.runs, backend, dtype_policy)
                if error:
                    errors[label] = error
                    continue
                times[label] += result["times_s"]
                first.setdefault(label, result["first_s"])
        print(f"machine: {describe()}")
        print(f"PWOC-3D, {HEIGHT}x{WIDTH} frame, batch 1, median of {args.rounds} x {args.runs} frames; "
              f"weights {weights}")
        print(f"{'runtime':<36}{'median s':>10}{'min s':>8}{'max s':>8}{'first s':>9}{'export s':>10}")
        for label, _, _, _, exported, _ in rows:
            if label in errors:
                print(f"{label:<36}failed: {errors[label]}")
                continue
            export = f"{exported:>10.1f}" if exported is not None else f"{'-':>10}"
            print(f"{label:<36}{statistics.median(times[label]):>10.3f}{min(times[label]):>8.3f}"
                  f"{max(times[label]):>8.3f}{first[label]:>9.1f}{export}")


if __name__ == "__main__":
    main()
