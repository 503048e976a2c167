"""Seconds per PWOC-3D training step per Keras backend and precision, and the synthetic pipeline's throughput.

Each backend runs in its own subprocess (the backend is fixed at import). A
step is one `train_on_batch` of the full model at batch 2, 256x512, with the
authors' multi-scale loss and the KITTI metrics, compiled as the backend does
best (TensorFlow: XLA and graph both tried; JAX: jit; PyTorch: eager), in each
precision asked for (float32, bfloat16, float16: Keras' float32,
mixed_bfloat16 and mixed_float16 policies; float16 adds loss scaling). One
model per precision lives in the same process and their steps are interleaved
(float32, bfloat16, float32, ...) so that other load on the machine hits them
alike; compare precisions within one backend's rows only. The median over the
steps after the first (compilation) is reported. The pipeline figure is
samples/s of the augmented synthetic `make_dataset` at the same size, to
compare with what the model consumes (batch / step time). The first line
names the machine (CPU model, cores, AMX / AVX512_BF16).

    python benchmarks/training.py [--steps 5] [--backends tensorflow jax torch]
        [--precisions float32 bfloat16] [--no-xla]
"""

import argparse
import json
import os
import subprocess
import sys
import time

from machine import describe

HEIGHT, WIDTH, BATCH = 256, 512, 2


def _batch(output_keys):
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.training.pipeline import make_dataset

    dataset = make_dataset(SyntheticScenes(BATCH, HEIGHT, WIDTH), batch_size=BATCH, output_keys=output_keys)
    inputs, targets = next(iter(dataset))
    return {k: v.numpy() for k, v in inputs.items()}, {k: v.numpy() for k, v in targets.items()}


def measure_steps(steps, jit_compile, precisions):
    """Child process: {precision: (first step seconds, median of the later steps)} on this process's backend."""
    import numpy as np

    from pwoc3d_keras.constants import PRECISIONS
    from pwoc3d_keras.models import PWOC3D, PWOC3DConfig
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.trainer import compile_for_recipe

    models = {}
    for precision in precisions:
        models[precision] = PWOC3D(PWOC3DConfig(variant="full", dtype_policy=PRECISIONS[precision]))
        compile_for_recipe(models[precision], get_recipe("flyingthings3d"), steps_per_epoch=1,
                           jit_compile=jit_compile)
    inputs, targets = _batch(list(models[precisions[0]].output))
    times = {precision: [] for precision in precisions}
    for _ in range(steps + 1):
        for precision, model in models.items():
            start = time.perf_counter()
            model.train_on_batch(inputs, targets)
            times[precision].append(time.perf_counter() - start)
    return {precision: (t[0], float(np.median(t[1:]))) for precision, t in times.items()}


def measure_pipeline(samples):
    """Samples/s of the augmented synthetic pipeline (rendering included), after one warm-up batch."""
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.training.pipeline import make_dataset

    source = SyntheticScenes(samples + BATCH, HEIGHT, WIDTH)
    dataset = make_dataset(source, batch_size=BATCH, augment=True, temporal_flip=True, shuffle=True)
    iterator = iter(dataset)
    next(iterator)
    start = time.perf_counter()
    count = sum(int(inputs["left_t0"].shape[0]) for inputs, _ in iterator)
    return count / (time.perf_counter() - start)


def _child(backend, jit_compile, steps, precisions):
    env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "3"}
    code = (
        "import json, sys; sys.path.insert(0, 'benchmarks'); import training; "
        f"print('RESULT', json.dumps(training.measure_steps({steps}, {jit_compile!r}, {list(precisions)!r})))"
    )
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    raise RuntimeError(f"{backend} run failed:\n{done.stderr[-3000:]}")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5, help="timed steps after the first (default 5)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--precisions", nargs="+", default=["float32", "bfloat16"],
                        choices=["float32", "bfloat16", "float16"])
    parser.add_argument("--no-xla", action="store_true", help="skip TensorFlow's XLA rows")
    parser.add_argument("--pipeline-samples", type=int, default=16)
    args = parser.parse_args()
    print(f"machine: {describe()}", flush=True)
    runs = {"tensorflow": [("XLA", True), ("graph", False)], "jax": [("jit", "auto")], "torch": [("eager", "auto")]}
    if args.no_xla:
        runs["tensorflow"] = runs["tensorflow"][1:]
    rows = []
    for backend in args.backends:
        for label, jit_compile in runs[backend]:
            for precision, (first, median) in _child(backend, jit_compile, args.steps, args.precisions).items():
                rows.append((f"{backend} ({label})", precision, first, median, BATCH / median))
                print(f"  {rows[-1][0]} {precision}: first step {first:.1f} s, median {median:.2f} s/step", flush=True)
    os.environ.setdefault("KERAS_BACKEND", "tensorflow")
    pipeline = measure_pipeline(args.pipeline_samples)
    print(f"\nfull model, batch {BATCH}, {HEIGHT}x{WIDTH}; median over {args.steps} steps after the first, "
          "precisions interleaved")
    print(f"{'backend':<20}{'precision':<11}{'first step s':>14}{'s/step':>10}{'samples/s':>12}")
    for name, precision, first, median, rate in rows:
        print(f"{name:<20}{precision:<11}{first:>14.1f}{median:>10.2f}{rate:>12.2f}")
    print(f"{'synthetic pipeline':<31}{'':>14}{'':>10}{pipeline:>12.2f}  (augmented, rendering included)")


if __name__ == "__main__":
    main()
