"""Where a training step of the default recipe spends its time, itemised, on TensorFlow.

Builds the synthetic recipe's model (each variant asked for: "fpn", the
first stage, and "full", the second), compiles it with the recipe, and
trains it on the recipe's own pipeline (fresh 128x256 scenes, batch 1,
one thread per operation). After warm-up steps it times --steps steps
(median seconds, and steps per minute), then records --profile-steps more
under TensorFlow's profiler and sums each operation's own time ("self
time", on every thread: two threads run side by side, so the sum exceeds
the wall time) into rows:

- convolutions, forward and backward, by the block they are in: feature
  pyramid, scene-flow estimators, occlusion estimators, context network;
- cost volumes, warps, occlusion masking, the pre/postprocessing resizes;
- the optimizer's update, and the rest (the loss, casts, concatenations,
  the metrics).

An operation belongs to the layer named in its scope
("pwoc3d_full/cost_volume_left_t1/..."; its gradient under
"gradient_tape/..."; the cost volume's written-out gradient under
"cost_volume_gradient/..."), and its kind to its type (a convolution is any
Conv2D / Conv2DBackprop* kernel with its fused bias and activation).
The first line names the machine (CPU model, cores, bfloat16 units).

    python benchmarks/training_profile.py [--variants fpn full] [--steps 20] [--profile-steps 5]
"""

import argparse
import collections
import glob
import json
import os
import re
import statistics
import tempfile
import time

from machine import describe

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

BLOCKS = (("feature_pyramid_network", "conv: feature pyramid"), ("scene_flow_estimator", "conv: scene flow"),
          ("occlusion_estimator", "conv: occlusion"), ("context_network", "conv: context"))
LAYERS = (("cost_volume", "cost volumes"), ("warp", "warps"), ("occlusion_mask", "occlusion masking"),
          ("preprocessing", "resizes"), ("postprocessing", "resizes"))
ROWS = (*(row for _, row in BLOCKS), "conv: other", "cost volumes", "warps", "occlusion masking", "resizes",
        "optimizer", "rest")
CONVOLUTION = re.compile(r"Conv2D")


def row_of(operation, kind):
    """The row of one profiled operation, from its scope (`operation`) and its type (`kind`)."""
    parts = operation.split("/")
    if parts[0] == "gradient_tape":
        parts = parts[1:]
    # A layer's operations are scoped "pwoc3d_*/<layer>/..."; a written-out gradient's by its own
    # top-level scope ("cost_volume_gradient/...").
    layer = parts[1] if len(parts) > 1 and parts[0].startswith("pwoc3d") else parts[0]
    if CONVOLUTION.search(kind):
        return next((row for prefix, row in BLOCKS if layer.startswith(prefix)), "conv: other")
    if parts[0].startswith(("adam", "sgd")):
        return "optimizer"
    return next((row for prefix, row in LAYERS if layer.startswith(prefix)), "rest")


def _op_table(log_dir):
    """The profiler's per-operation statistics: a list of dicts (type, operation, occurrences, self time in us)."""
    from tensorflow.python.profiler.internal import _pywrap_profiler_plugin

    paths = glob.glob(os.path.join(log_dir, "**", "*.xplane.pb"), recursive=True)
    data, ok = _pywrap_profiler_plugin.xspace_to_tools_data(paths, "framework_op_stats", {})
    if not ok:
        raise RuntimeError(f"TensorFlow's profiler wrote no readable trace under {log_dir}")
    table = json.loads(data)[0]
    names = [column["id"] for column in table["cols"]]
    rows = [dict(zip(names, (cell["v"] for cell in row["c"]))) for row in table["rows"]]
    return [row for row in rows if row["type"] != "IDLE"]


def profile(variant, steps, profile_steps):
    """(median step seconds, {row: self ms per step}, operations per step, {type: ms} of "rest") of `variant`."""
    import tensorflow as tf

    from pwoc3d_keras.training.pipeline import make_dataset
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources
    from pwoc3d_keras.training.trainer import build_loss_and_metrics, build_model, compile_for_recipe

    recipe = get_recipe("synthetic")
    train_source, _ = recipe_sources(recipe, None, seed=0)
    model = build_model(variant, recipe.mean_pixel)
    compile_for_recipe(model, recipe, recipe.steps_per_epoch)
    batches = iter(make_dataset(train_source, batch_size=recipe.batch_size, shuffle=True, repeat=True, seed=0,
                                output_keys=list(model.output)))
    # As the trainer does, so that the warm-up traces the step once.
    build_loss_and_metrics(model, next(batches))
    for _ in range(3):
        model.train_on_batch(*next(batches))
    seconds = []
    for _ in range(steps):
        inputs, targets = next(batches)
        start = time.perf_counter()
        model.train_on_batch(inputs, targets)
        seconds.append(time.perf_counter() - start)
    with tempfile.TemporaryDirectory(prefix="pwoc3d-profile-") as log_dir:
        tf.profiler.experimental.start(log_dir)
        for _ in range(profile_steps):
            model.train_on_batch(*next(batches))
        tf.profiler.experimental.stop()
        table = _op_table(log_dir)
    spent, rest = collections.Counter(), collections.Counter()
    for row in table:
        milliseconds = row["total_self_time"] / 1e3 / profile_steps
        kind = row_of(row["operation"], row["type"])
        spent[kind] += milliseconds
        if kind == "rest":
            rest[row["type"]] += milliseconds
    operations = sum(row["occurrences"] for row in table) / profile_steps
    return statistics.median(seconds), {row: spent[row] for row in ROWS}, operations, rest


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", default=["fpn", "full"], choices=["basic", "fpn", "full"])
    parser.add_argument("--steps", type=int, default=20, help="timed steps after 3 of warm-up (default 20)")
    parser.add_argument("--profile-steps", type=int, default=5, help="profiled steps (default 5)")
    args = parser.parse_args()

    from pwoc3d_keras.training.threads import set_intra_op_threads

    set_intra_op_threads(1)
    print(describe())
    results = {variant: profile(variant, args.steps, args.profile_steps) for variant in args.variants}
    print()
    print("TensorFlow, the synthetic recipe's step: 128x256, batch 1, one thread per operation")
    header = "".join(f"{variant + ' ms':>12}{'share':>8}" for variant in results)
    print(f"{'row':24}{header}")
    for row in ROWS:
        cells = ""
        for _, rows, _, _ in results.values():
            total = sum(rows.values())
            cells += f"{rows[row]:12.1f}{100 * rows[row] / total:7.1f}%"
        print(f"{row:24}{cells}")
    print(f"{'self time, all rows':24}" + "".join(f"{sum(r[1].values()):12.1f}{'':8}" for r in results.values()))
    print(f"{'operations per step':24}" + "".join(f"{r[2]:12.0f}{'':8}" for r in results.values()))
    print(f"{'wall s per step':24}" + "".join(f"{r[0]:12.3f}{'':8}" for r in results.values()))
    print(f"{'steps per minute':24}" + "".join(f"{60 / r[0]:12.0f}{'':8}" for r in results.values()))
    for variant, (_, _, _, rest) in results.items():
        largest = ", ".join(f"{kind} {ms:.1f}" for kind, ms in rest.most_common(6))
        print(f"\n{variant}, the largest operation types in \"rest\" (ms per step): {largest}")


if __name__ == "__main__":
    main()
