"""Seconds per training step with the cost volume's gradient written out and left to automatic differentiation.

The stacked cost volume that training computes can differentiate through a
gradient written out (`pwoc3d_keras.layers.cost_volume.written_out_gradient`
says on which backends it does). This script times
the synthetic recipe's whole training step (128x256, batch 1, its optimizer,
loss and metrics, one thread per TensorFlow operation) both ways on each
backend asked for: two copies of the model with the same weights, one
traced with the written-out gradient, one with the backend differentiating
the gather and einsum of the same forward pass, their steps interleaved on
the same pre-rendered batches so that the machine's speed hits both alike.
Per variant (fpn, full) it prints the median seconds of --steps steps each
after 3 of warm-up, steps per minute and the ratio. Each backend runs in its
own process (Keras fixes the backend at import). The first line names the
machine.

    python benchmarks/cost_volume_gradient.py [--steps 20] [--backends tensorflow jax torch] [--variants fpn full]
"""

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time

from machine import describe

WAYS = ("written out", "autodiff")


@contextlib.contextmanager
def _gradient(way):
    """Trace (TensorFlow, JAX) or run (PyTorch) the cost volumes inside with their gradient computed `way`."""
    from pwoc3d_keras.layers import cost_volume

    rule = cost_volume.written_out_gradient
    cost_volume.written_out_gradient = lambda: way == "written out"
    try:
        yield
    finally:
        cost_volume.written_out_gradient = rule


def _measure(variant, steps):
    """{way: median step seconds} of `variant`, the two ways' steps interleaved."""
    import keras

    from pwoc3d_keras.training.pipeline import make_dataset
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources
    from pwoc3d_keras.training.trainer import build_loss_and_metrics, build_model, compile_for_recipe

    recipe = get_recipe("synthetic")
    train_source, _ = recipe_sources(recipe, None, seed=0)
    models = {way: build_model(variant, recipe.mean_pixel) for way in WAYS}
    models["autodiff"].set_weights(models["written out"].get_weights())
    dataset = make_dataset(train_source, batch_size=recipe.batch_size, shuffle=True, repeat=True, seed=0,
                           output_keys=list(models["autodiff"].output))
    batches = [keras.tree.map_structure(lambda t: t.numpy(), batch) for batch in dataset.take(steps + 4)]
    for way, model in models.items():
        compile_for_recipe(model, recipe, recipe.steps_per_epoch)
        with _gradient(way):
            build_loss_and_metrics(model, batches[0])
    seconds = {way: [] for way in WAYS}
    for index, batch in enumerate(batches[1:]):
        for way, model in models.items():
            with _gradient(way):
                start = time.perf_counter()
                model.train_on_batch(*batch)
                if index >= 3:
                    seconds[way].append(time.perf_counter() - start)
    return {way: statistics.median(times) for way, times in seconds.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20, help="timed steps of each way after 3 of warm-up (default 20)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"],
                        choices=["tensorflow", "jax", "torch"])
    parser.add_argument("--variants", nargs="+", default=["fpn", "full"], choices=["basic", "fpn", "full"])
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        from pwoc3d_keras.training.threads import set_intra_op_threads

        set_intra_op_threads(1)
        print(json.dumps({variant: _measure(variant, args.steps) for variant in args.variants}))
        return 0

    print(describe())
    print(f"the synthetic recipe's training step, 128x256, batch 1; median s of {args.steps} interleaved steps each")
    print(f"{'backend':<12}{'variant':<9}{'written out':>13}{'autodiff':>10}{'steps/min':>14}{'ratio':>8}")
    status = 0
    for backend in args.backends:
        env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "3"}
        command = [sys.executable, __file__, "--measure", "--steps", str(args.steps), "--variants", *args.variants]
        result = subprocess.run(command, env=env, capture_output=True, text=True)
        if result.returncode != 0:
            print(f"{backend:<12}failed: {result.stderr.strip().splitlines()[-1]}", flush=True)
            status = 1
            continue
        for variant, times in json.loads(result.stdout.strip().splitlines()[-1]).items():
            ours, theirs = times["written out"], times["autodiff"]
            print(f"{backend:<12}{variant:<9}{ours:>13.3f}{theirs:>10.3f}{f'{60 / ours:.0f} / {60 / theirs:.0f}':>14}"
                  f"{theirs / ours:>7.2f}x", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
