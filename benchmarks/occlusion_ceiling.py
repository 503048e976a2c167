"""The best occlusion AUC a mask at a pyramid level can score: the true masks, block-averaged to it.

The network's masks are at level 2 (a quarter of the input size per axis);
`evaluation.occlusion.OcclusionEvaluator` scores them against the true masks
at the input size after a bilinear resize. Occlusions a few input pixels wide
(the band an object uncovers as it moves) are then less than one mask pixel
wide, so even a perfect level-2 mask ranks some visible pixels beside them
above some occluded ones. For each pooling factor f (4 for level 2) this
prints, per view, the occluded share of the held-out scenes' pixels and the
AUC and best F1 of

    oracle = average_pool(true visibility, f x f), scored as the network's masks are

which is `losses.OcclusionLoss`'s target: what a level-2 mask that learnt that
loss perfectly would score. No network and no Keras; seconds.

    python benchmarks/occlusion_ceiling.py [--factors 2 4 8] [--scenes 16]
"""

import argparse

import numpy as np

from machine import describe
from pwoc3d_keras.contract import GT_OCCLUSION, OCCLUSION_VIEWS
from pwoc3d_keras.evaluation.occlusion import OcclusionEvaluator
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.sources import recipe_sources


def block_average(visibility, factor):
    """(H, W, C) -> (H // factor, W // factor, C): the mean of each factor x factor block (a remainder is cut)."""
    height, width = visibility.shape[0] // factor, visibility.shape[1] // factor
    blocks = visibility[: height * factor, : width * factor].reshape(height, factor, width, factor, -1)
    return blocks.mean(axis=(1, 3))


def ceiling(masks, factor):
    """{"occluded_<view>": share, "occlusion_auc_<view>": AUC, "occlusion_f1_<view>": F1} of the pooled masks."""
    evaluator = OcclusionEvaluator()
    occluded = np.zeros(len(OCCLUSION_VIEWS))
    for visibility in masks:
        evaluator.update(visibility, block_average(visibility, factor))
        occluded += (visibility <= 0.5).mean(axis=(0, 1))
    results = evaluator.results()
    results.update({f"occluded_{view}": share / len(masks) for view, share in zip(OCCLUSION_VIEWS, occluded)})
    return results


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--factors", type=int, nargs="+", default=[2, 4, 8],
                        help="pooling factors: 4 is level 2, where the network's masks are (default: 2 4 8)")
    parser.add_argument("--scenes", type=int, default=16, help="held-out scenes to pool over (default: 16, all)")
    args = parser.parse_args()
    _, held_out = recipe_sources(get_recipe("synthetic"))
    masks = [held_out[index][GT_OCCLUSION] for index in range(min(args.scenes, len(held_out)))]
    print(describe())
    print(f"{len(masks)} held-out scenes of {masks[0].shape[0]}x{masks[0].shape[1]}; "
          f"oracle = the true visibility block-averaged by the factor, bilinearly resized back")
    header = f"{'factor':>6}  " + "  ".join(f"{view:>26}" for view in OCCLUSION_VIEWS)
    print(header)
    print(f"{'':>6}  " + "  ".join(f"{'occluded %   AUC    F1':>26}" for _ in OCCLUSION_VIEWS))
    for factor in args.factors:
        results = ceiling(masks, factor)
        cells = [f"{100 * results[f'occluded_{view}']:>10.2f} {results[f'occlusion_auc_{view}']:>6.3f} "
                 f"{results[f'occlusion_f1_{view}']:>5.3f}" for view in OCCLUSION_VIEWS]
        print(f"{factor:>6}  " + "  ".join(f"{cell:>26}" for cell in cells))


if __name__ == "__main__":
    main()
