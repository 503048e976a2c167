"""Seconds of each frame of a `Predictor` run: its eager first batches, then its compiled call.

`Predictor` runs the first batches of each size eagerly and the later ones
through a compiled call (`EAGER_BATCHES` in `pwoc3d_keras/inference/predictor.py`).
This prints what that rule rests on. For each backend, in its own process
per row, one Predictor predicts `--frames` 375x1242 (KITTI-size) frames of
a synthetic scene with the full network (random weights), batch 1, and the
seconds of every frame are printed, for three rules:

- "eager": every batch eager (the rule set to never compile);
- "default": the rule as shipped;
- "compiled": every batch compiled, the first one included.

The total of the first N frames under each rule says from which count of
frames compiling pays on this machine. Rows interleave in `--rounds`
rounds; each frame's figure is the median over the rounds. The first line
names the machine.

Usage: python benchmarks/predictor_frames.py [--frames 5] [--rounds 2] [--backends tensorflow jax torch]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

from machine import describe

HEIGHT, WIDTH = 375, 1242
RULES = ("eager", "default", "compiled")


def child(rule, frames):
    """Predict `frames` frames under `rule`; print each frame's seconds as JSON."""
    import keras

    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.inference import Predictor, predictor
    from pwoc3d_keras.models import PWOC3D, PWOC3DConfig

    backend = keras.backend.backend()
    if rule == "eager":
        predictor.EAGER_BATCHES.pop(backend, None)
    elif rule == "compiled" and backend in predictor.EAGER_BATCHES:
        predictor.EAGER_BATCHES[backend] = 0
    sample = SyntheticScenes(1, HEIGHT, WIDTH)[0]
    sample = {key: sample[key] for key in IMAGE_KEYS}
    run = Predictor(PWOC3D(PWOC3DConfig(variant="full")), check_memory=False)
    seconds = []
    for _ in range(frames):
        start = time.perf_counter()
        run.predict_batch([sample])
        seconds.append(time.perf_counter() - start)
    print(json.dumps(seconds))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=5, help="frames per run (default 5)")
    parser.add_argument("--rounds", type=int, default=2, help="runs of each row (default 2)")
    parser.add_argument("--backends", nargs="+", default=["tensorflow", "jax", "torch"])
    parser.add_argument("--child", nargs=2, metavar=("RULE", "FRAMES"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(args.child[0], int(args.child[1]))

    print(describe())
    rows = [(backend, rule) for backend in args.backends for rule in RULES
            # PyTorch never compiles: its three rules are one.
            if backend != "torch" or rule == "eager"]
    runs = {row: [] for row in rows}
    for round_index in range(args.rounds):
        for backend, rule in rows:
            result = subprocess.run([sys.executable, __file__, "--child", rule, str(args.frames)],
                                    env={**os.environ, "KERAS_BACKEND": backend, "TF_CPP_MIN_LOG_LEVEL": "3"},
                                    capture_output=True, text=True)
            if result.returncode != 0:
                print(f"{backend} {rule}: failed ({result.returncode}): {result.stderr.strip().splitlines()[-1:]}")
                return 1
            runs[backend, rule].append(json.loads(result.stdout.strip().splitlines()[-1]))
            print(f"round {round_index + 1}: {backend} {rule} done", file=sys.stderr, flush=True)
    header = " ".join(f"{f'frame {i + 1}':>8}" for i in range(args.frames))
    print(f"{'backend':<11} {'rule':<9} {header} {'total':>8}   (seconds, median of {args.rounds} rounds)")
    for backend, rule in rows:
        frames = [statistics.median(run[i] for run in runs[backend, rule]) for i in range(args.frames)]
        print(f"{backend:<11} {rule:<9} " + " ".join(f"{s:8.2f}" for s in frames) + f" {sum(frames):8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
