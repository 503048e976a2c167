"""Peak memory of one prediction against `pwoc3d_keras.inference.memory`'s estimate.

For each backend, precision and frame size, a fresh process builds the model
(random weights: the memory does not depend on their values), predicts
`--frames` synthetic quadruples of that size through `Predictor` (three by
default: a Predictor's eager and compiled calls both, see its
`EAGER_BATCHES`), and reports its peak
resident set size (`ru_maxrss`) before and after the prediction. The table
prints the estimate beside the measured peak and their ratio; the estimate is
meant to be at or above the peak (ratio >= 1) without wasting much. `--onnx`
adds onnxruntime rows: each ONNX export named, run through `Predictor` as an
`OnnxNetwork` (no Keras in that process).

The first line names the machine. Peaks vary a little from run to run with
the allocator; compare within one run.

Usage: python benchmarks/memory.py [--sizes 384x1216 768x1536 1152x2304]
       [--backends tensorflow jax torch] [--precisions float32 bfloat16] [--variant full] [--frames 3]
       [--onnx pwoc3d.onnx pwoc3d-int8.onnx]
"""

import argparse
import json
import os
import resource
import subprocess
import sys

from machine import describe

GIB = 2.0**30


def _size(text):
    height, _, width = text.partition("x")
    return int(height), int(width)


def child(height, width, network, precision, frames):
    """Build, predict `frames` times, print the peaks as JSON (runs in the backend's own process).

    `network` is a variant, or the path of an ONNX file (`precision` then only names the row).
    """
    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.inference import Predictor
    from pwoc3d_keras.inference.memory import estimate_peak_bytes
    from pwoc3d_keras.inference.onnx_network import OnnxNetwork

    sample = SyntheticScenes(1, height, width)[0]
    sample = {key: sample[key] for key in IMAGE_KEYS}
    if network.endswith(".onnx"):
        model = OnnxNetwork(network)
    else:
        from pwoc3d_keras.constants import PRECISIONS
        from pwoc3d_keras.models import PWOC3D, PWOC3DConfig

        model = PWOC3D(PWOC3DConfig(variant=network, dtype_policy=PRECISIONS[precision]))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    Predictor(model, check_memory=False).predict([sample] * frames)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"before": before, "peak": peak,
                      "estimate": estimate_peak_bytes(model, height, width)}))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="+", type=_size, default=[(384, 1216), (768, 1536), (1152, 2304)],
                        metavar="HxW")
    parser.add_argument("--backends", nargs="*", default=["tensorflow", "jax", "torch"],
                        help="Keras backends to measure (none: only the --onnx files)")
    parser.add_argument("--precisions", nargs="+", default=["float32", "bfloat16"])
    parser.add_argument("--variant", default="full")
    parser.add_argument("--frames", type=int, default=3, help="frames predicted per process (default: 3)")
    parser.add_argument("--onnx", nargs="+", default=[], metavar="FILE",
                        help="ONNX exports to measure under onnxruntime too (pwoc3d export --format onnx)")
    parser.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        height, width, variant, precision, frames = args.child
        return child(int(height), int(width), variant, precision, int(frames))

    print(describe())
    print(f"{'backend':<11} {'precision':<9} {'size':>10} {'MP':>5} {'built GiB':>9} {'peak GiB':>8} "
          f"{'estimate GiB':>12} {'estimate/peak':>13}")
    rows = [(backend, precision, args.variant) for backend in args.backends for precision in args.precisions]
    # An ONNX row's child imports no Keras: KERAS_BACKEND=onnxruntime, which Keras refuses, would show if it did.
    rows += [("onnxruntime", os.path.basename(path)[:-len(".onnx")], os.path.abspath(path)) for path in args.onnx]
    for backend, precision, network in rows:
        for height, width in args.sizes:
            result = subprocess.run(
                [sys.executable, __file__, "--child", str(height), str(width), network, precision,
                 str(args.frames)],
                env={**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "3"},
                capture_output=True, text=True)
            if result.returncode != 0:
                print(f"{backend:<11} {precision:<9} {height}x{width}: failed ({result.returncode}): "
                      f"{result.stderr.strip().splitlines()[-1:]}")
                continue
            row = json.loads(result.stdout.strip().splitlines()[-1])
            print(f"{backend:<11} {precision[:9]:<9} {f'{height}x{width}':>10} {height * width / 1e6:5.2f} "
                  f"{row['before'] / GIB:9.2f} {row['peak'] / GIB:8.2f} {row['estimate'] / GIB:12.2f} "
                  f"{row['estimate'] / row['peak']:13.2f}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
