"""Where PyTorch's frame goes, by operator: `torch.profiler` over eager 375x1242 frames.

PyTorch runs the network eagerly (`torch.compile` of it had not finished
after 12 minutes on two cores), so nothing fuses a convolution's bias
addition and LeakyReLU into it as TensorFlow's graph does (`_FusedConv2D`).
This prints the operators' own CPU time per frame, averaged over the frames
profiled after one warm-up frame (random weights; the cost does not depend on
their values), grouped into the rows below, then the operators that took the
most. "bias and activation" counts every addition, so it bounds the bias
additions from above. `inference_mode`, as `Predictor` and `benchmarks/export.py` run it.

    python benchmarks/torch_operators.py [--frames 3] [--top 15]
"""

import argparse
import collections
import os

os.environ["KERAS_BACKEND"] = "torch"

import keras  # noqa: E402
import torch  # noqa: E402

from inference import HEIGHT, WIDTH, _images, _model  # noqa: E402
from machine import describe  # noqa: E402

# Row of an operator, by its name; the first row whose names include it.
GROUPS = {
    "convolution": ("aten::mkldnn_convolution", "aten::convolution", "aten::_convolution", "aten::conv2d",
                    "aten::conv_transpose2d", "aten::_slow_conv2d_forward", "aten::slow_conv_transpose2d"),
    "bias and activation": ("aten::add", "aten::add_", "aten::leaky_relu", "aten::sigmoid"),
    "gathers": ("aten::index_select", "aten::gather", "aten::index", "aten::take"),
    "matrix products": ("aten::bmm", "aten::matmul", "aten::mm", "aten::einsum"),
    "sums": ("aten::sum", "aten::mean"),
    "copies, fills, pads and concatenations": ("aten::copy_", "aten::contiguous", "aten::clone", "aten::cat",
                                               "aten::fill_", "aten::zero_", "aten::constant_pad_nd",
                                               "aten::pad", "aten::to", "aten::_to_copy"),
    "elementwise arithmetic": ("aten::mul", "aten::sub", "aten::div", "aten::floor", "aten::clamp",
                               "aten::minimum", "aten::maximum", "aten::where"),
}


def group_of(name):
    return next((group for group, names in GROUPS.items() if name in names), "rest")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=3, help="frames profiled after one warm-up (default 3)")
    parser.add_argument("--top", type=int, default=15, help="operators listed by own time (default 15)")
    args = parser.parse_args()
    model = _model(None, "full")
    images = {key: keras.ops.convert_to_tensor(value) for key, value in _images().items()}
    with torch.inference_mode():
        model(images, training=False)
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as profile:
            for _ in range(args.frames):
                model(images, training=False)
    events = profile.key_averages()
    own = {event.key: event.self_cpu_time_total / 1e6 / args.frames for event in events}
    calls = {event.key: event.count / args.frames for event in events}
    total = sum(own.values())
    rows = collections.Counter()
    for name, seconds in own.items():
        rows[group_of(name)] += seconds
    print(describe())
    print(f"PyTorch {torch.__version__}, {torch.get_num_threads()} threads, full variant, {HEIGHT}x{WIDTH}, "
          f"eager under inference_mode; own CPU time per frame, mean of {args.frames} frames: {total:.3f} s")
    for group in (*GROUPS, "rest"):
        print(f"  {group:<40}{rows[group]:>8.3f} s{100 * rows[group] / total:>7.1f} %")
    print(f"\n{'operator':<34}{'s/frame':>9}{'calls/frame':>13}  row")
    for name, seconds in sorted(own.items(), key=lambda item: -item[1])[: args.top]:
        print(f"  {name:<32}{seconds:>9.3f}{calls[name]:>13.0f}  {group_of(name)}")


if __name__ == "__main__":
    main()
