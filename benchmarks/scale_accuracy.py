"""What `--scale` costs in accuracy: one model scored at several scales on a validation split.

For each scale S, `Predictor(model, scale=S)` runs the network on the images
resized by S and brings the scene flow back to the input size; the table has
one row per scale (EPE and KITTI outlier rates, `pwoc3d_keras.evaluation`),
beside zero motion. The default split is the held-out synthetic scenes
(128x256, so 0.5 is the smallest scale: 64x128).

Usage: python benchmarks/scale_accuracy.py WEIGHTS [--scales 1 0.75 0.5] [--dataset synthetic]
"""

import argparse
import sys

from machine import describe


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("weights", help="weights of a trained model (any format load_pwoc3d reads)")
    parser.add_argument("--scales", nargs="+", type=float, default=[1.0, 0.75, 0.5])
    parser.add_argument("--dataset", default="synthetic")
    parser.add_argument("--limit", type=int, help="score the first N frames only")
    args = parser.parse_args()

    from pwoc3d_keras.evaluation.scoring import format_results, score
    from pwoc3d_keras.inference import Predictor
    from pwoc3d_keras.models import load_pwoc3d
    from pwoc3d_keras.training.sources import dataset_split

    print(describe())
    model = load_pwoc3d(args.weights)
    methods = {}
    for scale in args.scales:
        predictor = Predictor(model, scale=scale)
        methods[f"scale {scale:g}"] = lambda sample, p=predictor: p.predict_batch([sample])[0]["scene_flow"]
    source = dataset_split(args.dataset, "val")
    print(format_results(score(None, source, limit=args.limit, methods=methods, verbose=0)))


if __name__ == "__main__":
    sys.exit(main())
