"""The wall time of a one-frame `pwoc3d predict`, per Keras backend, and where it goes.

A user's first estimate is a whole process: the interpreter, the imports, the
network and its weights, one frame, the files. For each backend this runs,
in rounds that interleave the backends (so that the machine's hour hits them
alike):

- the command itself, `python -m pwoc3d_keras.cli predict WEIGHTS L0 R0 L1 R1
  -o OUT --overwrite` on one 375x1242 (KITTI-size) frame, timed from outside;
- a child process that does what the command does, step by step, through
  the same public functions (`load_pwoc3d`, `Predictor`, `write_outputs`),
  and times each step: importing Keras with its backend, importing the rest
  of pwoc3d_keras, building the network and reading the weights, reading
  the images, the frame, writing the results;
- `python -c pass`, the interpreter's own start and exit.

`--onnx FILE...` adds a row per ONNX export (`pwoc3d export --format onnx`,
float32 or int8): the same command and steps with the file as its network,
which onnxruntime runs and for which no Keras is imported.

It prints the median, minimum and maximum of each over the rounds (the first
round meets a cold file cache, so read the median). The frame is a scene
rendered by the built-in synthetic scenes; the weights are a random
initialisation of the full variant unless --weights names a file (a frame's
cost does not depend on the weights' values). The first line names the
machine.

Usage: python benchmarks/cold_start.py [--rounds 3] [--backends tensorflow jax torch] [--weights W]
       [--onnx pwoc3d.onnx pwoc3d-int8.onnx]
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

HEIGHT, WIDTH = 375, 1242
STEPS = ("import keras and its backend (or onnxruntime)", "import pwoc3d_keras", "build the network, read the weights",
         "read the images", "the frame", "write the results")


def _write_inputs(folder, weights):
    """Four PNG images of one synthetic scene and, unless `weights` is given, random weights; their paths."""
    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.io.images import write_image

    sample = SyntheticScenes(1, HEIGHT, WIDTH)[0]
    images = []
    for key in IMAGE_KEYS:
        images.append(os.path.join(folder, f"{key}.png"))
        write_image(images[-1], sample[key])
    if weights is None:
        from pwoc3d_keras.models import PWOC3D, PWOC3DConfig

        weights = os.path.join(folder, "random.weights.h5")
        PWOC3D(PWOC3DConfig(variant="full")).save_weights(weights)
    return weights, images


def _steps(weights, images, output):
    """The child: the command's steps, timed one by one; prints {step: seconds} as JSON."""
    seconds = {}
    start = time.perf_counter()

    def done(step):
        nonlocal start
        now = time.perf_counter()
        seconds[step] = now - start
        start = now

    if weights.endswith(".onnx"):
        import onnxruntime  # noqa: F401
    else:
        import keras  # noqa: F401

    done(STEPS[0])
    from pwoc3d_keras.inference import OutputOptions, Predictor, discover_samples, read_sample, write_outputs
    from pwoc3d_keras.inference.predictor import load_network

    done(STEPS[1])
    predictor = Predictor(load_network(weights))
    done(STEPS[2])
    (sample,) = discover_samples(images)
    loaded = read_sample(sample)
    done(STEPS[3])
    (result,) = predictor.predict_batch([loaded])
    done(STEPS[4])
    os.makedirs(output, exist_ok=True)
    write_outputs(OutputOptions(output), sample.name, loaded, result)
    done(STEPS[5])
    print(json.dumps(seconds))


def _timed(argv, env):
    start = time.perf_counter()
    result = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"{' '.join(argv[:4])} ... failed ({result.returncode}):\n{result.stderr[-3000:]}")
    return wall, result.stdout


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3, help="runs of each row per backend (default 3)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--weights", help="weights to load (default: a random initialisation)")
    parser.add_argument("--onnx", nargs="+", default=[], metavar="FILE",
                        help="ONNX exports to time too, run by onnxruntime (pwoc3d export --format onnx)")
    parser.add_argument("--steps", nargs=3, metavar=("WEIGHTS", "IMAGES", "OUTPUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.steps:
        weights, images, output = args.steps
        return _steps(weights, images.split(os.pathsep), output)

    print(f"machine: {describe()}")
    with tempfile.TemporaryDirectory(prefix="pwoc3d-cold-start-") as folder:
        weights, images = _write_inputs(folder, args.weights)
        # (row name, KERAS_BACKEND, the network the command is given)
        runs = [(backend, backend, weights) for backend in args.backends]
        runs += [(os.path.basename(path), "tensorflow", os.path.abspath(path)) for path in args.onnx]
        rows = {name: {"command": [], "interpreter": [], **{step: [] for step in STEPS}} for name, _, _ in runs}
        for _ in range(args.rounds):
            for name, backend, network in runs:
                env = {**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "2"}
                output = os.path.join(folder, f"out-{name}")
                row = rows[name]
                row["command"].append(_timed([sys.executable, "-m", "pwoc3d_keras.cli", "predict", network,
                                              *images, "-o", output, "--overwrite"], env)[0])
                _, printed = _timed([sys.executable, __file__, "--steps", network, os.pathsep.join(images),
                                     output + "-steps"], env)
                for step, seconds in json.loads(printed.strip().splitlines()[-1]).items():
                    row[step].append(seconds)
                row["interpreter"].append(_timed([sys.executable, "-c", "pass"], env)[0])
    print(f"one {HEIGHT}x{WIDTH} frame, float32, batch 1; seconds over {args.rounds} rounds, backends interleaved")
    print(f"{'network':<20}{'row':<48}{'median':>8}{'min':>8}{'max':>8}")
    for network, row in rows.items():
        for name, values in row.items():
            label = "the whole command, wall" if name == "command" else name
            print(f"{network:<20}{label:<48}{statistics.median(values):>8.2f}{min(values):>8.2f}"
                  f"{max(values):>8.2f}")


if __name__ == "__main__":
    main()
