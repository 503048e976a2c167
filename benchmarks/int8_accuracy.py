"""What int8 costs in accuracy: the float32 and int8 ONNX exports of one model, scored side by side.

1. WEIGHTS (a trained model, anything `load_pwoc3d` reads) is exported twice,
   `pwoc3d export --format onnx` and with `--quantize int8`, and both files run
   in onnxruntime on the held-out synthetic scenes of the "synthetic" recipe
   (the table of `pwoc3d train` and `benchmarks/synthetic_accuracy.py`). The
   int8 model must keep EPE SF within +2 % (relative) and the SF outlier rate
   within +0.5 points of float32's.
2. The recipe fixture's full checkpoint (tests/fixtures/recipe, rebuilt from
   its NumPy recipe as the tests do) is exported both ways and run on the
   fixture's two scenes. With the authors' outputs as the truth (no ground
   truth exists there), the same two figures, whose float32 values are ~0
   (parity), so the bound is the int8 EPE within 2 % of the mean |scene flow|
   and at most 0.5 % outliers (KITTI's: > 3 px and > 5 % in any of d0, flow, d1).

Both files run with onnxruntime's CPU provider. Prints the machine, both
tables and a line per bound; exits 1 if a bound is missed.

    python benchmarks/int8_accuracy.py WEIGHTS
"""

import argparse
import os
import pathlib
import sys
import tempfile

import numpy as np

from machine import describe

TESTS = pathlib.Path(__file__).resolve().parents[1] / "tests"
EPE_BOUND_RELATIVE = 0.02
OUTLIER_BOUND_POINTS = 0.5


def _exports(source, folder, name):
    """{"float32": path, "int8": path} of `source` exported to ONNX both ways."""
    from pwoc3d_keras.export import export_pwoc3d

    return {quantize or "float32": export_pwoc3d(source, os.path.join(folder, f"{name}-{quantize or 'float32'}.onnx"),
                                                 format="onnx", quantize=quantize, verbose=False)
            for quantize in (None, "int8")}


def _session(path):
    import onnxruntime

    session = onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
    return lambda images: session.run(["scene_flow"], images)[0]


def _bound_line(what, value, bound, unit):
    met = value <= bound
    print(f"{what}: {value:+.3f}{unit} (bound {bound:+g}{unit}): {'met' if met else 'MISSED'}")
    return met


def _trained_model(weights, folder):
    from pwoc3d_keras.contract import IMAGE_KEYS
    from pwoc3d_keras.evaluation.scene_flow import format_table
    from pwoc3d_keras.evaluation.scoring import score
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources

    sessions = {precision: _session(path) for precision, path in _exports(weights, folder, "trained").items()}
    _, val_source = recipe_sources(get_recipe("synthetic"))
    rows = {precision: f"ONNX {precision}" for precision in sessions}

    def estimate(precision):
        return lambda sample: sessions[precision]({key: sample[key][None] for key in IMAGE_KEYS})[0]

    results = score(None, val_source, methods={rows[p]: estimate(p) for p in sessions}, verbose=0)
    height, width = val_source[0]["left_t0"].shape[:2]
    print(f"\n{weights}: {len(val_source)} held-out synthetic scenes, {height}x{width}")
    print(format_table(results))
    reference, int8 = results[rows["float32"]], results[rows["int8"]]
    epe_change = 100 * (int8["epe_sf"] - reference["epe_sf"]) / reference["epe_sf"]
    print(f"EPE SF {reference['epe_sf']:.4f} -> {int8['epe_sf']:.4f} px; "
          f"SF outliers {reference['outliers_sf']:.3f} -> {int8['outliers_sf']:.3f} %")
    met = _bound_line("EPE SF change", epe_change, 100 * EPE_BOUND_RELATIVE, " %")
    return _bound_line("SF outliers change", int8["outliers_sf"] - reference["outliers_sf"],
                       OUTLIER_BOUND_POINTS, " points") and met


def _recipe_fixture(folder):
    sys.path.insert(0, str(TESTS / "models"))
    from recipe import SCENES, reference_outputs, relative_error, scene_images, write_recipe_checkpoint

    from pwoc3d_keras.evaluation.scene_flow import SceneFlowEvaluator

    checkpoint = write_recipe_checkpoint(os.path.join(folder, "pwoc3d-occ"), "occ")
    sessions = {precision: _session(path) for precision, path in _exports(checkpoint, folder, "recipe").items()}
    reference = reference_outputs()
    print("\nrecipe fixture, the authors' outputs as the truth")
    print(f"{'scene':<14}{'precision':<10}{'relative error':>15}{'EPE SF px':>11}{'mean |sf| px':>13}"
          f"{'max px':>8}{'outliers %':>11}")
    met = True
    for scene in SCENES:
        images = {key: np.asarray(value, np.float32) for key, value in scene_images(scene).items()}
        truth = reference[f"occ_{scene}_prediction"]
        magnitude = float(np.linalg.norm(truth, axis=-1).mean())
        for precision, run in sessions.items():
            estimate = run(images)[0]
            evaluator = SceneFlowEvaluator()
            evaluator.update(truth, np.ones_like(truth), estimate)
            results = evaluator.results()
            epe, outliers = results["epe_sf"], results["outliers_sf"]
            print(f"{scene:<14}{precision:<10}{relative_error(estimate, truth):>15.2e}{epe:>11.4f}{magnitude:>13.3f}"
                  f"{np.abs(estimate - truth).max():>8.3f}{outliers:>11.3f}")
            if precision == "int8":
                met &= _bound_line(f"{scene} int8 EPE SF / mean |scene flow|", 100 * epe / magnitude,
                                   100 * EPE_BOUND_RELATIVE, " %")
                met &= _bound_line(f"{scene} int8 outliers", outliers, OUTLIER_BOUND_POINTS, " %")
    return met


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("weights", help="a trained model: anything load_pwoc3d reads")
    args = parser.parse_args()
    os.environ["KERAS_BACKEND"] = "tensorflow"
    print(f"machine: {describe()}")
    with tempfile.TemporaryDirectory(prefix="pwoc3d-int8-") as folder:
        met = _trained_model(args.weights, folder)
        met = _recipe_fixture(folder) and met
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
