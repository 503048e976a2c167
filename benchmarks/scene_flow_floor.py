"""The SF outlier rate of a perfectly trained level-2 estimate, and where a model's outliers lie.

The network estimates the scene flow at level 2 (a quarter of the input size
per axis) and resizes it bilinearly to the input (`inference.predictor`), so an
object's edge is spread over about the four input pixels between two estimate
pixels. For each factor f (4 for level 2) this scores

    floor = bilinear_up(bilinear_down(ground truth, 1 / f))

the loss's target at that level brought back as the network's output is (both
resizes OpenCV's INTER_LINEAR, which shrinking by a whole factor samples as the
loss's `resize_bilinear` does: half-pixel centres, no antialiasing, values
unchanged): what an estimate that learnt the loss perfectly would score on the
held-out scenes. It is not a bound: the row "sampled" takes each estimate
pixel's value from the one input pixel at its centre instead, blending no edge,
which the loss does not ask for. With `--weights` it also scores each model and
splits its SF outliers by their distance to the nearest discontinuity of the
ground truth (two neighbours whose u, v, d0 or d1 differ by more than
`JUMP_PIXELS`): within 1 px, within 2 px, farther.

    python benchmarks/scene_flow_floor.py [--factors 4 2] [--weights runs/synthetic/best.weights.h5 ...]
"""

import argparse

import cv2
import numpy as np

from machine import describe
from pwoc3d_keras.contract import GT_SCENE_FLOW, GT_VALID, PRED_SCENE_FLOW
from pwoc3d_keras.evaluation.scene_flow import SceneFlowEvaluator
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.sources import recipe_sources

JUMP_PIXELS = 1.0
# Chebyshev distances (px) of the bands around the discontinuities.
BANDS = (1, 2)
COMPONENTS = ("D1", "D2", "Fl", "SF")


def discontinuities(scene_flow):
    """(H, W) bool: pixels with a 4-neighbour whose u, v, d0 or d1 differs by more than JUMP_PIXELS."""
    jump = np.zeros(scene_flow.shape[:2], bool)
    rows = np.abs(np.diff(scene_flow, axis=0)).max(axis=-1) > JUMP_PIXELS
    columns = np.abs(np.diff(scene_flow, axis=1)).max(axis=-1) > JUMP_PIXELS
    jump[1:] |= rows
    jump[:-1] |= rows
    jump[:, 1:] |= columns
    jump[:, :-1] |= columns
    return jump


def band(jump, distance):
    """(H, W) bool: pixels within `distance` px (Chebyshev) of a discontinuity."""
    size = 2 * distance + 1
    return cv2.dilate(jump.astype(np.uint8), np.ones((size, size), np.uint8)) > 0


def floor_estimate(scene_flow, factor, sampled=False):
    """The ground truth at 1 / factor, resized as the loss resizes it (or `sampled`), then as the output is."""
    height, width = scene_flow.shape[:2]
    if sampled:
        low = scene_flow[factor // 2::factor, factor // 2::factor][: height // factor, : width // factor]
    else:
        low = cv2.resize(scene_flow, (width // factor, height // factor), interpolation=cv2.INTER_LINEAR)
    return cv2.resize(low, (width, height), interpolation=cv2.INTER_LINEAR)


def scores(estimates, samples, bands):
    """One estimate's row: D1, D2, Fl, SF %; SF % within each band and beyond the widest; share of outliers in it.

    `estimates` yields one (H, W, 4) estimate per sample. One `SceneFlowEvaluator`
    per band takes the band as its foreground, so that its "_fg" rate is the
    band's and its "_bg" rate the rest of the frame's.
    """
    evaluators = {distance: SceneFlowEvaluator() for distance in BANDS}
    far = max(BANDS)
    known = known_in_far = 0
    for sample, near, estimate in zip(samples, bands, estimates):
        for distance, evaluator in evaluators.items():
            evaluator.update(sample[GT_SCENE_FLOW], sample[GT_VALID], estimate, near[distance])
        valid = np.all(sample[GT_VALID] > 0, axis=-1)
        known, known_in_far = known + valid.sum(), known_in_far + (valid & near[far]).sum()
    results = {distance: evaluator.results() for distance, evaluator in evaluators.items()}
    overall = results[far]
    share = results[far]["outliers_sf_fg"] * known_in_far / max(overall["outliers_sf"] * known, 1e-12)
    return ([overall[f"outliers_{component.lower()}"] for component in COMPONENTS]
            + [results[distance]["outliers_sf_fg"] for distance in BANDS]
            + [overall["outliers_sf_bg"], 100 * share])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--factors", type=int, nargs="+", default=[4, 2],
                        help="resize factors: 4 is level 2, where the network estimates (default: 4 2)")
    parser.add_argument("--weights", nargs="*", default=[], help="models to score beside the floors")
    parser.add_argument("--scenes", type=int, default=16, help="held-out scenes to score (default: 16, all)")
    args = parser.parse_args()
    _, held_out = recipe_sources(get_recipe("synthetic"))
    samples = [held_out[index] for index in range(min(args.scenes, len(held_out)))]
    bands = [{d: band(discontinuities(s[GT_SCENE_FLOW]), d) for d in BANDS} for s in samples]
    pixels = sum(s[GT_SCENE_FLOW].shape[0] * s[GT_SCENE_FLOW].shape[1] for s in samples)
    shares = ", ".join(f"{100 * sum(b[d].sum() for b in bands) / pixels:.2f} % within {d} px" for d in BANDS)
    print(describe())
    print(f"{len(samples)} held-out scenes of {samples[0][GT_SCENE_FLOW].shape[0]}x"
          f"{samples[0][GT_SCENE_FLOW].shape[1]}; discontinuities: neighbours whose u, v, d0 or d1 differ by "
          f"> {JUMP_PIXELS:g} px ({shares} of one)")
    rows = {}
    for factor in args.factors:
        for sampled, name in ((False, "floor"), (True, "sampled")):
            estimates = (floor_estimate(sample[GT_SCENE_FLOW], factor, sampled) for sample in samples)
            rows[f"{name} at 1/{factor}"] = scores(estimates, samples, bands)
    if args.weights:
        from pwoc3d_keras.inference.predictor import Predictor
        from pwoc3d_keras.models import load_pwoc3d

        for path in args.weights:
            predictor = Predictor(load_pwoc3d(path))
            estimates = (predictor.predict_batch([sample])[0][PRED_SCENE_FLOW] for sample in samples)
            rows[path] = scores(estimates, samples, bands)
    far = max(BANDS)
    headers = [f"{component} %" for component in COMPONENTS]
    headers += [f"SF % <= {d} px" for d in BANDS] + [f"SF % > {far} px", f"outliers <= {far} px %"]
    width = max(len(name) for name in rows)
    print(f"{'estimate':<{width}}  " + "  ".join(f"{h:>15}" for h in headers))
    for name, cells in rows.items():
        print(f"{name:<{width}}  " + "  ".join(f"{cell:>15.2f}" for cell in cells))


if __name__ == "__main__":
    main()
