"""Accuracy after a fixed training budget on the synthetic scenes, next to zero motion and OpenCV.

Trains PWOC-3D with the "synthetic" recipe for `--minutes` (through
`pwoc3d_keras.training.train`), then scores the held-out synthetic scenes
(the fixed validation seed) for the trained model, a classical OpenCV
baseline and the zero-motion estimate, printed as one table:

    OpenCV: d0 = StereoSGBM(left_t0, right_t0); d1 = StereoSGBM(left_t1, right_t1)
    carried to left_t0's grid along the flow; (u, v) = DISOpticalFlow(left_t0 -> left_t1).

    python benchmarks/synthetic_accuracy.py [--minutes 30] [--output runs/synthetic_accuracy]
"""

import argparse

import cv2
import numpy as np

NUM_DISPARITIES = 64


def _gray(image):
    return cv2.cvtColor(np.round(image * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)


def _disparity(matcher, left, right):
    disparity = matcher.compute(_gray(left), _gray(right)).astype(np.float32) / 16.0
    return np.maximum(disparity, 0.0)


def opencv_scene_flow(sample):
    """(height, width, 4) u, v, d0, d1 of the classical baseline for one sample."""
    matcher = cv2.StereoSGBM_create(minDisparity=0, numDisparities=NUM_DISPARITIES, blockSize=5,
                                    P1=8 * 25, P2=32 * 25, uniquenessRatio=5, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(
        _gray(sample["left_t0"]), _gray(sample["left_t1"]), None)
    d0 = _disparity(matcher, sample["left_t0"], sample["right_t0"])
    disparity_t1 = _disparity(matcher, sample["left_t1"], sample["right_t1"])
    height, width = d0.shape
    x, y = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    d1 = cv2.remap(disparity_t1, x + flow[..., 0], y + flow[..., 1], cv2.INTER_LINEAR,
                   borderMode=cv2.BORDER_REPLICATE)
    return np.dstack([flow, d0, d1]).astype(np.float32)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=30.0, help="training budget (default 30)")
    parser.add_argument("--output", default="runs/synthetic_accuracy", help="run folder (resumed if it exists)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.scoring import score
    from pwoc3d_keras.training.sources import recipe_sources
    from pwoc3d_keras.training.trainer import train
    from pwoc3d_keras.training.evaluation import format_table

    model, history = train("synthetic", args.output, time_budget=args.minutes * 60.0, seed=args.seed, verbose=2)
    epochs = len(history.history.get("loss", []))
    recipe = get_recipe("synthetic")
    _, val_source = recipe_sources(recipe)
    print(f"\nheld-out synthetic scenes: {len(val_source)}; epochs trained in this run: {epochs} "
          f"(at most {epochs * recipe.steps_per_epoch} steps of batch {recipe.batch_size})")
    print(format_table(score(model, val_source, methods={"OpenCV SGBM + DIS": opencv_scene_flow})))


if __name__ == "__main__":
    main()
