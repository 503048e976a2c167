"""Milliseconds of one cost volume, per backend, in `correlation`'s two forms.

For the level-2 and level-3 shapes of a 375x1242 frame (the network runs at
384x1280: 96x320 with 32 channels, 48x160 with 64), batch 1, r = 4, the 2D
(81 shifts) and 1D (9 shifts) volumes are timed forward and forward plus the
gradient with respect to both inputs, compiled as the backend does best
(`tf.function`, `jax.jit`, PyTorch eager), median of --runs calls after one
warm-up call, in both forms of `pwoc3d_keras.layers.cost_volume.correlation`:
"stacked" (a gather of the shifts of each row, an einsum over the channels)
and "sliced" (a slice, a product and a channel sum per shift). These are the
figures behind `fastest_form`, the rule `CostVolume` picks a form by; the
whole network's frame and training step decide it, this the why. Each backend
runs in its own process; the first line names the machine.

    python benchmarks/cost_volume.py [--runs 7] [--backends tensorflow jax torch]
"""

import argparse
import json
import os
import subprocess
import sys
import time

from machine import describe

SHAPES = ((96, 320, 32), (48, 160, 64))
SEARCH_RANGE = 4


def _compiled(volume, backend):
    """(forward, forward and gradient) of `volume(features, warped)`, compiled for `backend`."""
    if backend == "tensorflow":
        import tensorflow as tf

        def gradient(a, b):
            with tf.GradientTape() as tape:
                tape.watch([a, b])
                loss = tf.reduce_sum(tf.square(volume(a, b)))
            return tape.gradient(loss, [a, b])

        return tf.function(volume), tf.function(gradient)
    if backend == "jax":
        import jax
        import jax.numpy as jnp

        return jax.jit(volume), jax.jit(jax.grad(lambda a, b: jnp.sum(jnp.square(volume(a, b))), argnums=(0, 1)))
    import torch

    def forward(a, b):
        with torch.no_grad():
            return volume(a, b)

    def gradient(a, b):
        a, b = a.detach().requires_grad_(), b.detach().requires_grad_()
        return torch.autograd.grad(torch.sum(torch.square(volume(a, b))), [a, b])

    return forward, gradient


def median_ms(run, a, b, runs):
    """Median milliseconds of `run(a, b)` (outputs fetched to NumPy) over `runs` calls after one warm-up call."""
    import keras
    import numpy as np

    keras.tree.map_structure(keras.ops.convert_to_numpy, run(a, b))
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        keras.tree.map_structure(keras.ops.convert_to_numpy, run(a, b))
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def _measure(runs):
    import keras
    import numpy as np

    from pwoc3d_keras.layers.cost_volume import FORMS, correlation, displacements

    backend = keras.backend.backend()
    rng = np.random.default_rng(0)
    rows = []
    for height, width, channels in SHAPES:
        a, b = (keras.ops.convert_to_tensor(rng.standard_normal((1, height, width, channels), dtype=np.float32))
                for _ in range(2))
        for dimension in (2, 1):
            offsets = displacements(SEARCH_RANGE, dimension)
            row = {"shape": f"{height}x{width}x{channels}", "dimension": dimension}
            for form in FORMS:
                for kind, run in zip(("forward", "gradient"),
                                     _compiled(lambda x, y, form=form: correlation(x, y, offsets, form), backend)):
                    row[f"{form} {kind}"] = median_ms(run, a, b, runs)
            rows.append(row)
    print(json.dumps({"backend": backend, "rows": rows}))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="timed calls per entry (default 7)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return _measure(args.runs)

    print(f"machine: {describe()}")
    print(f"median ms of {args.runs} calls, batch 1, r = {SEARCH_RANGE}")
    columns = ("stacked forward", "sliced forward", "stacked gradient", "sliced gradient")
    print(f"{'backend':<12}{'shape':<12}{'volume':<8}" + "".join(f"{c:>17}" for c in columns))
    for backend in args.backends:
        env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "3"}
        result = subprocess.run([sys.executable, __file__, "--measure", "--runs", str(args.runs)],
                                env=env, capture_output=True, text=True)
        if result.returncode != 0:
            print(f"{backend:<12}failed: {result.stderr.strip().splitlines()[-1]}", flush=True)
            continue
        for row in json.loads(result.stdout.strip().splitlines()[-1])["rows"]:
            print(f"{backend:<12}{row['shape']:<12}{str(row['dimension']) + 'D':<8}"
                  + "".join(f"{row[c]:>17.1f}" for c in columns), flush=True)


if __name__ == "__main__":
    sys.exit(main())
