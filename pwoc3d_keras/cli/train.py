"""`pwoc3d train`: train PWOC-3D with a recipe, then score and picture the result."""

import argparse
import os

from pwoc3d_keras.cli import EXIT_OK, add_precision_argument, dtype_policy, non_negative, whole_number

DEFAULT_RECIPE = "synthetic"


def add_parser(subparsers):
    from pwoc3d_keras.constants import DISTRIBUTIONS, VARIANTS
    from pwoc3d_keras.training.recipes import LOSSES, RECIPES, VISIBILITY_SOURCES

    synthetic = RECIPES["synthetic"]
    parser = subparsers.add_parser(
        "train",
        help="train PWOC-3D (default: a few minutes on built-in synthetic scenes)",
        description=(
            "Train PWOC-3D with a recipe: 'synthetic' (the default; scenes "
            "rendered on the fly, no download, a "
            f"{synthetic.time_budget_minutes:g}-minute budget), 'flyingthings3d' (the "
            "authors' pretraining) or 'kitti' (the authors' fine-tuning, from "
            "FlyingThings3D weights), without ground truth 'self-supervised' (the stereo "
            "sequences in --data-root; with --weights, adapting a model to them) or "
            "'self-supervised-synthetic' (the synthetic scenes' images only; docs/self-supervised.md). "
            "Writes to the output folder: backup/ (rerunning the "
            "same command resumes at the next unfinished epoch), best.weights.h5 (lowest "
            "validation SF outlier rate; self-supervised: lowest validation loss), training_log.csv, "
            "logs/ (TensorBoard), and at the "
            "end the table of EPE and outlier rates on the validation split next to the "
            "zero-motion estimate (results.txt; without ground truth, the photometric error) and "
            "pictures of one validation sample."
        ),
    )
    parser.add_argument("--recipe", default=DEFAULT_RECIPE, help=f"recipe: {', '.join(RECIPES)} (default %(default)s)")
    parser.add_argument("--data-root", help="the dataset's folder (not needed for synthetic); for "
                                            "self-supervised, stereo sequences: left/ and right/, KITTI raw "
                                            "image_02/ and image_03/, or a folder of such folders")
    parser.add_argument("--output", help="output folder (default runs/RECIPE)")
    parser.add_argument("--epochs", type=whole_number, help="epochs (default: the recipe's)")
    parser.add_argument("--steps-per-epoch", type=whole_number,
                        help="steps per epoch (default: the recipe's, times the recipe's budgets that "
                             "--time-budget holds when the run follows it, or one pass)")
    parser.add_argument("--batch-size", type=whole_number, help="batch size (default: the recipe's)")
    parser.add_argument("--weights", help="initial weights: .keras, .weights.h5 or an authors' checkpoint")
    parser.add_argument("--variant", default="full", choices=VARIANTS,
                        help="network variant (default %(default)s)")
    parser.add_argument("--loss", choices=LOSSES,
                        help="loss: the authors' or the paper's multi-scale weights, the fine-tuning loss, or "
                             "the self-supervised one, which reads the images only (default: the recipe's)")
    parser.add_argument("--visibility", choices=VISIBILITY_SOURCES,
                        help="self-supervised loss: which pixels count, from the estimate's own geometry "
                             "(geometric) or the network's occlusion masks (network) (default: the recipe's, "
                             "geometric)")
    parser.add_argument("--occlusion-loss", type=non_negative, metavar="WEIGHT",
                        help="also train the occlusion masks on the true ones with this weight (binary "
                             "cross-entropy at level 2, the occluded and the visible pixels weighted to half "
                             "each; synthetic scenes only; the measured weight is 3). A departure from the paper, "
                             "whose masks learn without occlusion labels (default: 0, none)")
    parser.add_argument("--staged", action=argparse.BooleanOptionalAction, default=None,
                        help="train the full variant without occlusion first, then with it (default: the "
                             "recipe's choice for a run from scratch; synthetic and self-supervised stage, the "
                             "authors' recipes, runs from --weights and runs with --occlusion-loss do not)")
    parser.add_argument("--time-budget", type=non_negative, metavar="MINUTES",
                        help="stop after this many minutes (default: the recipe's; 0 for none); the synthetic "
                             "recipe follows the budget unless --epochs is given: its learning rate and "
                             "stages go by the share of the budget spent")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the initial weights, data order, augmentation and scenes (default 0)")
    parser.add_argument("--distribute", default="none", choices=DISTRIBUTIONS,
                        help="train on several devices: 'mirrored' (TensorFlow, the GPUs of this host); "
                             "'multi-worker' (TensorFlow, several hosts, one process each with TF_CONFIG); "
                             "'data-parallel' (JAX: every device of every process; PyTorch: one device per "
                             "process, started by torchrun; several hosts with the KERAS_DISTRIBUTION_* "
                             "variables). --batch-size is then the global batch and only process 0 writes "
                             "(default %(default)s; docs/distributed.md)")
    add_precision_argument(parser)
    parser.set_defaults(run=run)


def _budget_seconds(args, recipe):
    # --time-budget is finite and >= 0 (its argparse type); 0 means none.
    minutes = recipe.time_budget_minutes if args.time_budget is None else args.time_budget
    return minutes * 60.0 if minutes else None


def run(args):
    from pwoc3d_keras.training.distribution import make_distribution
    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.trainer import train

    distribution = make_distribution(args.distribute)
    recipe = get_recipe(args.recipe)
    report = train(
        recipe=recipe.name, output_dir=args.output or os.path.join("runs", recipe.name), data_root=args.data_root,
        variant=args.variant, weights=args.weights, epochs=args.epochs, steps_per_epoch=args.steps_per_epoch,
        batch_size=args.batch_size, loss=args.loss, occlusion_loss=args.occlusion_loss, visibility=args.visibility,
        staged=args.staged,
        time_budget=_budget_seconds(args, recipe), seed=args.seed, dtype_policy=dtype_policy(args),
        distribute=distribution,
    )
    if report.table is not None:
        print("\n" + report.summary())
    return EXIT_OK
