"""What bfloat16 (or float16) costs in accuracy: the same weights in float32 and in a half type.

Loads `--weights` (anything `load_pwoc3d` reads: .keras, .weights.h5, an
authors' checkpoint, a published name) twice, under Keras' float32 policy and
under mixed_bfloat16 (or mixed_float16 with `--precision float16`), and scores
both on the held-out synthetic scenes of the "synthetic" recipe (the split and
table of `benchmarks/synthetic_accuracy.py` and `pwoc3d train`), next to the
zero-motion estimate. Printed: the table, the max |difference| in pixels of
the two scene flows over all frames, and the change of EPE SF (relative) and
of the SF outlier rate (points) against the bounds the half type must meet:
EPE SF within 1 % of float32's and SF outliers within 0.2 points.

    python benchmarks/precision_accuracy.py --weights runs/synthetic/best.weights.h5 [--precision bfloat16]
"""

import argparse

import numpy as np

from machine import describe

EPE_BOUND_RELATIVE = 0.01
OUTLIER_BOUND_POINTS = 0.2


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", required=True, help="weights file or name that load_pwoc3d reads")
    parser.add_argument("--precision", default="bfloat16", choices=["bfloat16", "float16"])
    args = parser.parse_args()

    import keras

    from pwoc3d_keras.constants import PRECISIONS
    from pwoc3d_keras.contract import PRED_SCENE_FLOW
    from pwoc3d_keras.evaluation.scene_flow import format_table
    from pwoc3d_keras.evaluation.scoring import score
    from pwoc3d_keras.inference import Predictor
    from pwoc3d_keras.models import load_pwoc3d
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources

    print(f"machine: {describe()}; backend {keras.backend.backend()}")
    predictors = {precision: Predictor(load_pwoc3d(args.weights, dtype_policy=PRECISIONS[precision]))
                  for precision in ("float32", args.precision)}
    _, val_source = recipe_sources(get_recipe("synthetic"))
    rows = {precision: f"PWOC-3D {precision}" for precision in predictors}
    latest, largest = {}, []

    def estimate(precision):
        def run(sample):
            latest[precision] = predictors[precision].predict_batch([sample])[0][PRED_SCENE_FLOW]
            if precision == args.precision:
                largest.append(float(np.abs(latest[precision] - latest["float32"]).max()))
            return latest[precision]

        return run

    # Methods run in order for each frame: float32 first, then the half type.
    results = score(None, val_source, methods={rows[p]: estimate(p) for p in predictors})
    height, width = val_source[0]["left_t0"].shape[:2]
    print(f"\n{args.weights}: {len(val_source)} held-out synthetic scenes, {height}x{width}")
    print(format_table(results))

    reference, half = results[rows["float32"]], results[rows[args.precision]]
    epe_change = (half["epe_sf"] - reference["epe_sf"]) / reference["epe_sf"]
    outlier_change = half["outliers_sf"] - reference["outliers_sf"]
    print(f"\nmax |{args.precision} - float32| over all frames: {max(largest):.4f} px "
          f"(per frame: {min(largest):.4f} ... {max(largest):.4f} px)")
    print(f"EPE SF: {reference['epe_sf']:.4f} -> {half['epe_sf']:.4f} px, {100 * epe_change:+.3f} % "
          f"(bound +-{100 * EPE_BOUND_RELATIVE:g} %): {'met' if abs(epe_change) <= EPE_BOUND_RELATIVE else 'MISSED'}")
    print(f"SF outliers: {reference['outliers_sf']:.3f} -> {half['outliers_sf']:.3f} %, {outlier_change:+.3f} points "
          f"(bound +-{OUTLIER_BOUND_POINTS:g}): "
          f"{'met' if abs(outlier_change) <= OUTLIER_BOUND_POINTS else 'MISSED'}")


if __name__ == "__main__":
    main()
