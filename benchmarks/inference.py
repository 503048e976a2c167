"""Inference speed of PWOC-3D on a 375x1242 (KITTI-size) frame, per Keras backend.

For each backend (in its own process, since Keras fixes its backend at import)
this prints the median seconds per frame (batch 1, float32, after warm-up,
compiled as the backend does best: `jit_compile` for TensorFlow when it is
faster, `jax.jit`, PyTorch eager), the achieved GFLOP/s, the peak resident
memory, and in the same process the GFLOP/s of a 4096x4096 float32 matmul,
which bounds what the convolutions can reach on this machine.

The model's GFLOP count is read off the TensorFlow graph of one frame: two
FLOPs per multiply-add of every convolution and transposed convolution
(useful work only: a transposed convolution counts its input pixels times
its kernel), which is what dominates the network.

The frame is a quadruple rendered by the built-in synthetic scenes; the
weights are a random initialisation unless --weights names a file (the
network's cost does not depend on the weights' values).

Usage: python benchmarks/inference.py [--runs 10] [--backends tensorflow jax torch]
       [--weights CHECKPOINT] [--variant full]
"""

import argparse
import json
import os
import subprocess
import sys
import time

HEIGHT, WIDTH = 375, 1242


def _images():
    """One synthetic quadruple of the KITTI size, batch 1 (NumPy)."""
    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    sample = SyntheticScenes(1, HEIGHT, WIDTH)[0]
    return {key: sample[key][None] for key in IMAGE_KEYS}


def _model(weights, variant):
    from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, load_pwoc3d

    if weights:
        return load_pwoc3d(weights)
    return PWOC3D(PWOC3DConfig(variant=variant))


def _matmul_gflops(runs=5):
    """GFLOP/s of a 4096x4096 float32 matmul in the current backend."""
    import keras
    import numpy as np

    n = 4096
    a = keras.ops.convert_to_tensor(np.random.default_rng(0).random((n, n), dtype=np.float32))
    matmul = keras.ops.matmul
    if keras.backend.backend() == "jax":
        import jax

        matmul = jax.jit(keras.ops.matmul)
    keras.ops.convert_to_numpy(matmul(a, a))
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        keras.ops.convert_to_numpy(matmul(a, a))
        times.append(time.perf_counter() - start)
    return 2 * n**3 / min(times) / 1e9


def _forward(model, backend):
    """The fastest compiled forward function of `model` in `backend`."""
    import keras

    from pwoc3d_keras.contract import PRED_SCENE_FLOW

    if backend == "jax":
        import jax

        state = (
            [v.value for v in model.trainable_variables],
            [v.value for v in model.non_trainable_variables],
        )

        @jax.jit
        def run(images):
            outputs, _ = model.stateless_call(*state, images, training=False)
            return outputs[PRED_SCENE_FLOW]

        return run
    if backend == "tensorflow":
        import tensorflow as tf

        return tf.function(lambda images: model(images, training=False)[PRED_SCENE_FLOW],
                           jit_compile=os.environ.get("PWOC3D_TF_JIT") == "1")
    import torch

    def run(images):
        with torch.inference_mode():
            return model(images, training=False)[PRED_SCENE_FLOW]

    return run


def _measure(args):
    """Runs inside the backend's own process; prints one JSON line."""
    import resource

    import keras
    import numpy as np

    backend = keras.backend.backend()
    model = _model(args.weights, args.variant)
    images = {k: keras.ops.convert_to_tensor(v) for k, v in _images().items()}
    forward = _forward(model, backend)
    start = time.perf_counter()
    keras.ops.convert_to_numpy(forward(images))
    first = time.perf_counter() - start
    times = []
    for _ in range(args.runs):
        start = time.perf_counter()
        keras.ops.convert_to_numpy(forward(images))
        times.append(time.perf_counter() - start)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({
        "backend": backend,
        "first_s": first,
        "median_s": float(np.median(times)),
        "min_s": float(np.min(times)),
        "peak_mib": peak_mib,
        "matmul_gflops": _matmul_gflops(),
    }))


def count_gflops(weights, variant):
    """Convolution GFLOPs of one 375x1242 frame, from the TensorFlow graph."""
    os.environ["KERAS_BACKEND"] = "tensorflow"
    import numpy as np
    import tensorflow as tf

    model = _model(weights, variant)
    images = {k: tf.constant(v) for k, v in _images().items()}
    graph = tf.function(lambda x: model(x, training=False)).get_concrete_function(images).graph
    flops = 0
    for op in graph.get_operations():
        if op.type in ("Conv2D", "_FusedConv2D"):
            kernel = op.inputs[1].shape
            flops += 2 * np.prod(op.outputs[0].shape) * kernel[0] * kernel[1] * kernel[2]
        elif op.type == "Conv2DBackpropInput":
            kernel, grad = op.inputs[1].shape, op.inputs[2].shape
            flops += 2 * np.prod(grad) * kernel[0] * kernel[1] * kernel[2]
    return flops / 1e9


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=10, help="timed frames per backend (default 10)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--weights", default=None, help="weights to load (default: random init)")
    parser.add_argument("--variant", default="full", choices=["full", "fpn", "basic"])
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return _measure(args)

    gflops = count_gflops(args.weights, args.variant)
    print(f"PWOC-3D {args.variant}, {HEIGHT}x{WIDTH} frame, batch 1, float32: {gflops:.1f} GFLOP")
    print(f"{'backend':<22}{'median s':>10}{'min s':>8}{'first s':>9}{'GFLOP/s':>9}"
          f"{'matmul GFLOP/s':>16}{'peak MiB':>10}")
    variants = [(b, {}) for b in args.backends]
    if "tensorflow" in args.backends:
        variants.insert(1, ("tensorflow", {"PWOC3D_TF_JIT": "1"}))
    for backend, extra in variants:
        env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "2", **extra}
        command = [sys.executable, __file__, "--measure", "--runs", str(args.runs), "--variant", args.variant]
        if args.weights:
            command += ["--weights", args.weights]
        result = subprocess.run(command, env=env, capture_output=True, text=True)
        label = backend + (" (XLA)" if extra else "")
        if result.returncode != 0:
            print(f"{label:<22}failed: {result.stderr.strip().splitlines()[-1]}")
            continue
        r = json.loads(result.stdout.strip().splitlines()[-1])
        print(f"{label:<22}{r['median_s']:>10.3f}{r['min_s']:>8.3f}{r['first_s']:>9.1f}"
              f"{gflops / r['median_s']:>9.0f}{r['matmul_gflops']:>16.0f}{r['peak_mib']:>10.0f}")


if __name__ == "__main__":
    main()
