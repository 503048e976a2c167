"""Accuracy after fixed training budgets on the synthetic scenes: a learning curve, and Table I at equal budget.

For each variant and each budget of M minutes, trains PWOC-3D from scratch
with the "synthetic" recipe through `pwoc3d_keras.training.trainer.train`
(the recipe following a budget of M minutes, `budget_schedule.py`; the full
variant with the recipe's staged start), then scores the held-out synthetic
scenes (the fixed validation split) next to OpenCV SGBM + DIS and zero motion.
Prints each run's table, then a summary (steps, SF %, EPE SF, D1-fg %, the
occlusion AUC of the three masks) and writes a plot of SF % against minutes.

    # the learning curve of the default (full) model
    python benchmarks/synthetic_accuracy.py --minutes 5 10 20 40
    # the paper's Table I (basic, +FPN, +FPN+occlusion) after the same minutes
    python benchmarks/synthetic_accuracy.py --minutes 10 --variants basic fpn full

Runs are resumed from their folders under --output, so an interrupted sweep
continues where it stopped. Figures depend on the machine: it is printed first.
"""

import argparse
import csv
import os

from machine import describe

VARIANT_ROWS = {"basic": "basic", "fpn": "+FPN", "full": "+FPN +Occ"}


def _epochs_trained(run_folder):
    """Epochs recorded in the run's training logs (both stages of a staged run)."""
    from pwoc3d_keras.training.callbacks import TRAINING_LOG
    from pwoc3d_keras.training.trainer import STAGE_ONE_FOLDER

    epochs = 0
    for folder in (os.path.join(run_folder, STAGE_ONE_FOLDER), run_folder):
        log = os.path.join(folder, TRAINING_LOG)
        if os.path.exists(log):
            with open(log, newline="") as f:
                epochs += sum(1 for _ in csv.DictReader(f))
    return epochs


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, nargs="+", default=[10.0],
                        help="training budgets in minutes of wall time, one run each (default 10)")
    parser.add_argument("--variants", nargs="+", default=["full"], choices=tuple(VARIANT_ROWS),
                        help="network variants, one run per budget each (default full)")
    parser.add_argument("--output", default="runs/synthetic_accuracy", help="folder of the runs (resumed)")
    parser.add_argument("--plot", help="PNG of SF %% against minutes (default OUTPUT/learning_curve.png)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(describe())

    from line_plot import save_line_plot
    from pwoc3d_keras.contract import OCCLUSION_VIEWS
    from pwoc3d_keras.evaluation.occlusion import format_occlusion_table
    from pwoc3d_keras.evaluation.opencv_baseline import OPENCV_ROW, opencv_scene_flow
    from pwoc3d_keras.evaluation.scene_flow import format_table, text_table
    from pwoc3d_keras.evaluation.scoring import MODEL_ROW, ZERO_ROW, score
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.sources import recipe_sources
    from pwoc3d_keras.training.threads import set_intra_op_threads
    from pwoc3d_keras.training.trainer import train

    recipe = get_recipe("synthetic")
    # Before the baseline's scoring starts TensorFlow, which fixes its threads.
    set_intra_op_threads(recipe.intra_op_threads)
    _, val_source = recipe_sources(recipe)
    references = score(None, val_source, methods={OPENCV_ROW: opencv_scene_flow}, verbose=0)
    summary = [["variant", "minutes", "epochs", "SF %", "EPE SF", "D1-fg %", "SF-fg %",
                *(f"AUC {view}" for view in OCCLUSION_VIEWS)]]
    curves = {}
    for variant in args.variants:
        for minutes in args.minutes:
            folder = os.path.join(args.output, f"{variant}_{minutes:g}min")
            print(f"\n== {VARIANT_ROWS[variant]} ({variant}), {minutes:g} minutes: {folder}")
            # Not evaluate: the baseline, which the run's own report would score again, is scored once above.
            model = train("synthetic", folder, variant=variant, time_budget=minutes * 60.0, seed=args.seed,
                          verbose=2, evaluate=False).model
            results = score(model, val_source, verbose=0)
            ours = results[MODEL_ROW]
            print(format_table({MODEL_ROW: ours, OPENCV_ROW: references[OPENCV_ROW], ZERO_ROW: references[ZERO_ROW]}))
            print(format_occlusion_table(results))
            summary.append([VARIANT_ROWS[variant], f"{minutes:g}", str(_epochs_trained(folder)),
                            *(f"{ours[key]:.2f}" for key in ("outliers_sf", "epe_sf", "outliers_d1_fg",
                                                             "outliers_sf_fg")),
                            *(f"{ours[f'occlusion_auc_{view}']:.3f}" if f"occlusion_auc_{view}" in ours else "n/a"
                              for view in OCCLUSION_VIEWS)])
            xs, ys = curves.setdefault(f"{VARIANT_ROWS[variant]} SF %", ([], []))
            xs.append(minutes)
            ys.append(ours["outliers_sf"])
    for method in (OPENCV_ROW, ZERO_ROW):
        row = references[method]
        summary.append([method, "-", "-", *(f"{row[key]:.2f}" for key in ("outliers_sf", "epe_sf", "outliers_d1_fg",
                                                                         "outliers_sf_fg")), "-", "-", "-"])
    print("\n" + text_table(summary))
    plot = args.plot or os.path.join(args.output, "learning_curve.png")
    save_line_plot(plot, curves, "minutes of training (wall time)", "SF outliers %",
                   "PWOC-3D on the held-out synthetic scenes",
                   {method: references[method]["outliers_sf"] for method in (ZERO_ROW, OPENCV_ROW)})
    print(f"plot: {plot}")


if __name__ == "__main__":
    main()
