"""Milliseconds of one cost volume written six ways, on one backend: is there a faster form for it?

`correlation` ships two forms ("stacked" and "sliced", benchmarks/cost_volume.py
times both on every backend). Under `jax.jit` the stacked one is used and
still runs several times slower than TensorFlow's sliced one; this script
times four more ways of writing the same sums in `keras.ops` beside the two:

- "stacked, autodiff": the stacked form without its written-out gradient
  (`written_out_gradient`), the backend differentiating its gather and
  einsum;
- "slices + einsum": per row shift, the column shifts stacked from slices
  (no gather), then the stacked form's einsum;
- "take + product and sum": the stacked form's gather, then a broadcast
  product and a channel sum instead of the einsum;
- "one stack + einsum": all shifts stacked from slices into one
  (batch, height, width, K, channels) tensor and one einsum.

Same compilation and timing as benchmarks/cost_volume.py (batch 1, r = 4,
median of --runs calls after a warm-up call, forward and forward plus
gradient), and each form's largest difference from the stacked one. The
shapes are level 2 and level 3 of a 375x1242 frame, or with `--sizes
training` of the synthetic recipe's 128x256 scenes (32x64x32 and 16x32x64).
The first line names the machine.

    KERAS_BACKEND=jax python benchmarks/cost_volume_forms.py [--runs 7] [--sizes frame|training]
"""

import argparse
import itertools
import math
import sys

import keras
import numpy as np
from keras import ops

from cost_volume import SEARCH_RANGE, SHAPES, _compiled, median_ms
from machine import describe
from pwoc3d_keras.layers.cost_volume import _padded, _stacked, correlation, displacements

TRAINING_SHAPES = ((32, 64, 32), (16, 32, 64))


def _row_shifts(warped, offsets):
    """(the padded rows of one row shift dy, its column starts in the padded map), per run of one dy."""
    padded, top, left = _padded(warped, offsets)
    height = ops.shape(warped)[1]
    for dy, run in itertools.groupby(offsets, key=lambda offset: offset[0]):
        yield padded[:, top + dy : top + dy + height], [left + dx for _, dx in run]


def stacked_autodiff(features, warped, offsets):
    return _stacked(features, warped, offsets) / math.sqrt(features.shape[-1])


def slices_einsum(features, warped, offsets):
    width = ops.shape(warped)[2]
    costs = []
    for rows, starts in _row_shifts(warped, offsets):
        shifted = ops.stack([rows[:, :, start : start + width] for start in starts], axis=3)
        costs.append(ops.einsum("bhwc,bhwkc->bhwk", features, shifted))
    return ops.concatenate(costs, axis=-1) / math.sqrt(features.shape[-1])


def take_product_sum(features, warped, offsets):
    columns = ops.arange(ops.shape(warped)[2])[:, None]
    costs = []
    for rows, starts in _row_shifts(warped, offsets):
        shifted = ops.take(rows, columns + ops.convert_to_tensor(starts)[None, :], axis=2)
        costs.append(ops.sum(features[:, :, :, None, :] * shifted, axis=-1))
    return ops.concatenate(costs, axis=-1) / math.sqrt(features.shape[-1])


def one_stack_einsum(features, warped, offsets):
    width = ops.shape(warped)[2]
    shifted = ops.stack([rows[:, :, start : start + width]
                         for rows, starts in _row_shifts(warped, offsets) for start in starts], axis=3)
    return ops.einsum("bhwc,bhwkc->bhwk", features, shifted) / math.sqrt(features.shape[-1])


FORMS = {
    "stacked": lambda f, w, offsets: correlation(f, w, offsets, form="stacked"),
    "stacked, autodiff": stacked_autodiff,
    "sliced": lambda f, w, offsets: correlation(f, w, offsets, form="sliced"),
    "slices + einsum": slices_einsum,
    "take + product and sum": take_product_sum,
    "one stack + einsum": one_stack_einsum,
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=7, help="timed calls per entry (default 7)")
    parser.add_argument("--sizes", choices=("frame", "training"), default="frame",
                        help="level 2 and 3 of a 375x1242 frame (default) or of a 128x256 training scene")
    args = parser.parse_args()

    backend = keras.backend.backend()
    print(f"machine: {describe()}")
    print(f"backend {backend}, median ms of {args.runs} calls, batch 1, r = {SEARCH_RANGE}")
    print(f"{'shape':<12}{'volume':<8}{'form':<24}{'forward':>10}{'gradient':>10}{'max diff':>10}")
    rng = np.random.default_rng(0)
    for height, width, channels in SHAPES if args.sizes == "frame" else TRAINING_SHAPES:
        a, b = (ops.convert_to_tensor(rng.standard_normal((1, height, width, channels), dtype=np.float32))
                for _ in range(2))
        for dimension in (2, 1):
            offsets = displacements(SEARCH_RANGE, dimension)
            reference = ops.convert_to_numpy(correlation(a, b, offsets, form="stacked"))
            for name, form in FORMS.items():
                forward, gradient = _compiled(lambda x, y, form=form: form(x, y, offsets), backend)
                difference = np.max(np.abs(ops.convert_to_numpy(forward(a, b)) - reference))
                print(f"{f'{height}x{width}x{channels}':<12}{f'{dimension}D':<8}{name:<24}"
                      f"{median_ms(forward, a, b, args.runs):>10.1f}{median_ms(gradient, a, b, args.runs):>10.1f}"
                      f"{difference:>10.1e}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
