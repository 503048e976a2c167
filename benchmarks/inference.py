"""Inference speed of PWOC-3D on a 375x1242 (KITTI-size) frame, per Keras backend and precision.

For each backend (in its own process, since Keras fixes its backend at import)
this prints, per precision (float32, bfloat16, float16: Keras' float32,
mixed_bfloat16 and mixed_float16 policies), the median seconds per frame
(batch 1, after warm-up, compiled as the backend does best: `jit_compile` for
TensorFlow when it is faster, `jax.jit`, PyTorch eager), the achieved GFLOP/s,
and in the same process the GFLOP/s of a 4096x4096 matmul in that precision,
which bounds what the convolutions can reach. The precisions' repetitions are
interleaved (float32, bfloat16, float32, ...) so that other load on the machine
hits them alike; compare precisions within one backend's rows only.

Then, per backend and precision, the itemised time of an eager forward pass
(PyTorch under `inference_mode`, as timed): the seconds per frame in the
convolutions of each block (feature pyramid, scene-flow estimators,
occlusion estimators, context network), in the parts that are float32 under
every policy (warps, cost volumes, occlusion masking, the pre/postprocessing
resizes), in the concatenations and in the rest, with each row's share.
Each layer's `__call__` is timed, so a layer's time includes the casts Keras
inserts at its inputs. Eager timings are slower than compiled ones (no
fusion, and a dispatch per operation); the shares say where the time goes.

The model's GFLOP count is read off the TensorFlow graph of one frame: two
FLOPs per multiply-add of every convolution and transposed convolution
(useful work only: a transposed convolution counts its input pixels times
its kernel), which is what dominates the network.

The frame is a quadruple rendered by the built-in synthetic scenes; the
weights are a random initialisation unless --weights names a file (the
network's cost does not depend on the weights' values). The first line names
the machine (CPU model, cores, AMX / AVX512_BF16).

Usage: python benchmarks/inference.py [--runs 10] [--backends tensorflow jax torch]
       [--precisions float32 bfloat16] [--profile-runs 1] [--weights CHECKPOINT] [--variant full]
"""

import argparse
import collections
import json
import os
import subprocess
import sys
import time

from machine import describe

HEIGHT, WIDTH = 375, 1242
# The rows of the profile: convolutions by the block (sub-network) they are in, then the other layers timed.
CONVOLUTION_BLOCKS = {"feature_pyramid_network": "conv: pyramid", "scene_flow_estimator": "conv: scene flow",
                      "occlusion_estimator": "conv: occlusion", "context_network": "conv: context"}
PROFILE_ROWS = (*CONVOLUTION_BLOCKS.values(), "warps", "cost volumes", "occlusion masking", "resizes",
                "concatenations")


def _images():
    """One synthetic quadruple of the KITTI size, batch 1 (NumPy)."""
    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    sample = SyntheticScenes(1, HEIGHT, WIDTH)[0]
    return {key: sample[key][None] for key in IMAGE_KEYS}


def _model(weights, variant, precision="float32"):
    from pwoc3d_keras.constants import PRECISIONS
    from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, load_pwoc3d

    if weights:
        return load_pwoc3d(weights, dtype_policy=PRECISIONS[precision])
    return PWOC3D(PWOC3DConfig(variant=variant, dtype_policy=PRECISIONS[precision]))


def _matmul_gflops(dtype, runs=3):
    """GFLOP/s of a 4096x4096 matmul in `dtype` in the current backend."""
    import keras
    import numpy as np

    n = 4096
    a = keras.ops.cast(np.random.default_rng(0).random((n, n), dtype=np.float32), dtype)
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


def _profile_rows(model):
    """{layer class: row} of the layers timed, and {id(convolution): row} of its convolutions."""
    import keras

    from pwoc3d_keras.layers import CostVolume, OcclusionMask, Postprocessing, Preprocessing, SceneFlowWarp

    classes = {
        keras.layers.Conv2D: None, keras.layers.Conv2DTranspose: None,
        SceneFlowWarp: "warps", CostVolume: "cost volumes", OcclusionMask: "occlusion masking",
        Preprocessing: "resizes", Postprocessing: "resizes", keras.layers.Concatenate: "concatenations",
    }
    blocks = {}
    for block in model.layers:
        row = next((row for prefix, row in CONVOLUTION_BLOCKS.items() if block.name.startswith(prefix)), None)
        for layer in getattr(block, "layers", []) if row else []:
            if isinstance(layer, (keras.layers.Conv2D, keras.layers.Conv2DTranspose)):
                blocks[id(layer)] = row
    return classes, blocks


def _profile(model, images, runs, backend):
    """Seconds per eager forward pass and {row: seconds per pass} for `PROFILE_ROWS`."""
    import contextlib

    import keras

    def finish(outputs):
        for x in keras.tree.flatten(outputs):
            if hasattr(x, "block_until_ready"):
                x.block_until_ready()
        return outputs

    no_autograd = contextlib.nullcontext()
    if backend == "torch":
        import torch

        no_autograd = torch.inference_mode()
    classes, blocks = _profile_rows(model)
    spent = collections.Counter()
    originals = {}
    for cls, row in classes.items():
        originals[cls] = cls.__call__

        def timed(self, *args, _call=originals[cls], _row=row, **kwargs):
            start = time.perf_counter()
            outputs = finish(_call(self, *args, **kwargs))
            spent[_row or blocks[id(self)]] += time.perf_counter() - start
            return outputs

        cls.__call__ = timed
    try:
        with no_autograd:
            finish(model(images, training=False))
            spent.clear()
            start = time.perf_counter()
            for _ in range(runs):
                finish(model(images, training=False))
            total = (time.perf_counter() - start) / runs
    finally:
        for cls, call in originals.items():
            cls.__call__ = call
    return total, {row: spent[row] / runs for row in PROFILE_ROWS}


def _measure(args):
    """Runs inside the backend's own process; prints one JSON line."""
    import keras
    import numpy as np

    backend = keras.backend.backend()
    images = {k: keras.ops.convert_to_tensor(v) for k, v in _images().items()}
    models = {p: _model(args.weights, args.variant, p) for p in args.precisions}
    forwards = {p: _forward(models[p], backend) for p in args.precisions}
    first, times = {}, {p: [] for p in args.precisions}
    for precision, forward in forwards.items():
        start = time.perf_counter()
        keras.ops.convert_to_numpy(forward(images))
        first[precision] = time.perf_counter() - start
    for _ in range(args.runs):
        for precision, forward in forwards.items():
            start = time.perf_counter()
            keras.ops.convert_to_numpy(forward(images))
            times[precision].append(time.perf_counter() - start)
    results = {}
    for precision in args.precisions:
        results[precision] = {
            "first_s": first[precision],
            "median_s": float(np.median(times[precision])),
            "matmul_gflops": _matmul_gflops(precision),
        }
        if args.profile_runs:
            eager_s, seconds = _profile(models[precision], images, args.profile_runs, backend)
            results[precision].update(eager_s=eager_s, seconds=seconds)
    print(json.dumps({"backend": backend, "results": results}))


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
    parser.add_argument("--runs", type=int, default=10, help="timed frames per backend and precision (default 10)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--precisions", nargs="+", default=["float32", "bfloat16"],
                        choices=["float32", "bfloat16", "float16"])
    parser.add_argument("--profile-runs", type=int, default=1,
                        help="eager forward passes timed per layer (default 1; 0 skips the profile)")
    parser.add_argument("--no-xla", action="store_true", help="skip the TensorFlow XLA rows")
    parser.add_argument("--weights", default=None, help="weights to load (default: random init)")
    parser.add_argument("--variant", default="full", choices=["full", "fpn", "basic"])
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return _measure(args)

    print(f"machine: {describe()}")
    gflops = count_gflops(args.weights, args.variant)
    print(f"PWOC-3D {args.variant}, {HEIGHT}x{WIDTH} frame, batch 1: {gflops:.1f} GFLOP; "
          f"median of {args.runs} frames, precisions interleaved")
    print(f"{'backend':<18}{'precision':<11}{'median s':>10}{'first s':>9}{'GFLOP/s':>9}{'matmul GFLOP/s':>16}")
    variants = [(b, {}) for b in args.backends]
    if "tensorflow" in args.backends and not args.no_xla:
        variants.insert(1, ("tensorflow", {"PWOC3D_TF_JIT": "1"}))
    profiles = []
    for backend, extra in variants:
        env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "2", **extra}
        command = [sys.executable, __file__, "--measure", "--runs", str(args.runs), "--variant", args.variant,
                   "--precisions", *args.precisions, "--profile-runs", str(0 if extra else args.profile_runs)]
        if args.weights:
            command += ["--weights", args.weights]
        result = subprocess.run(command, env=env, capture_output=True, text=True)
        label = backend + (" (XLA)" if extra else "")
        if result.returncode != 0:
            print(f"{label:<18}failed: {result.stderr.strip().splitlines()[-1]}", flush=True)
            continue
        measured = json.loads(result.stdout.strip().splitlines()[-1])["results"]
        for precision, r in measured.items():
            print(f"{label:<18}{precision:<11}{r['median_s']:>10.3f}{r['first_s']:>9.1f}"
                  f"{gflops / r['median_s']:>9.0f}{r['matmul_gflops']:>16.0f}", flush=True)
            if "seconds" in r:
                profiles.append((label, precision, r))
    for label, precision, r in profiles:
        print(f"\n{label}, {precision}: an eager forward pass, {r['eager_s']:.3f} s "
              "(casts at a layer's inputs count to it)")
        rest = r["eager_s"] - sum(r["seconds"].values())
        for row, seconds in [*r["seconds"].items(), ("rest", rest)]:
            print(f"  {row:<20}{seconds:>8.3f} s{100 * seconds / r['eager_s']:>7.1f} %")


if __name__ == "__main__":
    main()
