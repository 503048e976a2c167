"""`pwoc3d evaluate`: EPE and KITTI outlier rates of weights on a dataset split."""

from pwoc3d_keras.cli import EXIT_OK, add_precision_argument, dtype_policy, whole_number
from pwoc3d_keras.constants import DATASETS


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "evaluate",
        help="score weights on a dataset split next to the zero-motion estimate",
        description=(
            "Run PWOC-3D over every frame of a split (batch 1, frames at their own size) and "
            "print the end-point errors (EPE D1, D2, Fl, SF, pixels) and KITTI outlier rates "
            "(> 3 px and > 5 %) pooled over all valid pixels, with background/foreground rates "
            "where the dataset has object maps (KITTI, synthetic), next to the zero-motion "
            "estimate. '--dataset synthetic' scores the held-out scenes of 'pwoc3d train'."
        ),
    )
    parser.add_argument("weights", help="weights: .keras, .weights.h5, an authors' checkpoint, or a name "
                                        "of the published weights (kitti, ft3d; see 'pwoc3d weights')")
    parser.add_argument("--dataset", required=True, choices=DATASETS, help="dataset to score on")
    parser.add_argument("--data-root", help="the dataset's folder (not needed for synthetic)")
    parser.add_argument("--split", default="val", help="split (default %(default)s: the authors' validation split)")
    parser.add_argument("--ground-truth", default="occ", choices=("occ", "noc"),
                        help="KITTI only: all pixels (occ) or non-occluded ones (noc) (default %(default)s)")
    parser.add_argument("--limit", type=whole_number, help="score the first N frames only")
    add_precision_argument(parser)
    parser.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.evaluation.scoring import format_results, score
    from pwoc3d_keras.models import load_pwoc3d
    from pwoc3d_keras.training.sources import dataset_split

    source = dataset_split(args.dataset, args.split, args.data_root, args.ground_truth)
    model = load_pwoc3d(args.weights, dtype_policy=dtype_policy(args))
    frames = len(source) if args.limit is None else min(args.limit, len(source))
    print(f"scoring {args.weights} on {args.dataset} {args.split} ({frames} frames) in {args.precision}")
    results = score(model, source, limit=args.limit)
    print(format_results(results))
    return EXIT_OK
