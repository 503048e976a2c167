"""Why the label-free occlusion masks learn little: their gradient, their saturation and their ranking, per level.

For a full PWOC-3D (a fresh one, or the weights given) on the held-out
synthetic scenes (TensorFlow backend), prints per pyramid level:

1. the gradient norm of the authors' multi-scale loss (the training loss of
   the default recipe) with respect to the weights of the level's occlusion
   estimator, beside that of its scene-flow estimator, averaged over the
   scenes; and the mean |d loss / d mask| that reaches the masks;
2. the masks themselves: mean, standard deviation and the sigmoid's slope
   m (1 - m) at them (0.25 at 0.5, 0.105 at the start value 0.88, 0.001 at
   0.999: how much of a gradient still moves a mask);
3. the ROC AUC of each view's mask at that level against the true
   occlusion, block-averaged to the level's size (`evaluation.occlusion`).

    python benchmarks/occlusion_diagnosis.py [WEIGHTS] [--scenes 8]
"""

import argparse
import os

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import keras  # noqa: E402
import numpy as np  # noqa: E402
import tensorflow as tf  # noqa: E402

from machine import describe  # noqa: E402
from occlusion_ceiling import block_average  # noqa: E402
from pwoc3d_keras.constants import PYRAMID_LEVELS  # noqa: E402
from pwoc3d_keras.contract import GT_OCCLUSION, IMAGE_KEYS, MULTISCALE_KEYS, OCCLUSION_VIEWS  # noqa: E402
from pwoc3d_keras.evaluation.occlusion import OcclusionEvaluator  # noqa: E402
from pwoc3d_keras.training.losses import multiscale_loss  # noqa: E402
from pwoc3d_keras.training.pipeline import make_dataset  # noqa: E402
from pwoc3d_keras.training.recipes import get_recipe  # noqa: E402
from pwoc3d_keras.training.sources import recipe_sources  # noqa: E402
from pwoc3d_keras.training.trainer import build_model  # noqa: E402


def _global_norm(gradients):
    return float(tf.linalg.global_norm([g for g in gradients if g is not None]))


def _mask_model(model):
    """The model with, besides its outputs, every level's three masks (the second input of each mask layer)."""
    masks = {(view, level): model.get_layer(f"mask_{view}_{level}").input[1]
             for level in PYRAMID_LEVELS for view in OCCLUSION_VIEWS}
    return keras.Model(model.inputs, {"outputs": model.outputs, "masks": masks}), list(masks)


def diagnose(model, batches):
    """Per level: gradient norms (occlusion, scene flow, |dL/dmask|), mask statistics and AUC per view."""
    probe, keys = _mask_model(model)
    losses, weights = multiscale_loss("authors")
    names = list(model.output)
    rows = {level: {"occ": [], "sf": [], "dmask": [], "masks": {v: [] for v in OCCLUSION_VIEWS}}
            for level in PYRAMID_LEVELS}
    evaluators = {level: OcclusionEvaluator() for level in PYRAMID_LEVELS}
    for inputs, targets, occlusion in batches:
        with tf.GradientTape() as tape:
            result = probe(inputs, training=True)
            outputs = dict(zip(names, result["outputs"]))
            masks = [result["masks"][key] for key in keys]
            loss = sum(weights[key] * losses[key](targets[key], outputs[key]) for key in MULTISCALE_KEYS)
        estimators = {level: (model.get_layer(f"occlusion_estimator_{level}").trainable_weights,
                              model.get_layer(f"scene_flow_estimator_{level}").trainable_weights)
                      for level in PYRAMID_LEVELS}
        flat = [w for level in PYRAMID_LEVELS for group in estimators[level] for w in group]
        gradients = tape.gradient(loss, flat + masks)
        position = 0
        for level in PYRAMID_LEVELS:
            occ, sf = estimators[level]
            rows[level]["occ"].append(_global_norm(gradients[position:position + len(occ)]))
            position += len(occ)
            rows[level]["sf"].append(_global_norm(gradients[position:position + len(sf)]))
            position += len(sf)
        mask_gradients = gradients[position:]
        for (view, level), mask, gradient in zip(keys, masks, mask_gradients):
            rows[level]["dmask"].append(float(tf.reduce_mean(tf.abs(gradient))))
            rows[level]["masks"][view].append(np.asarray(mask))
        for level in PYRAMID_LEVELS:
            soft = np.concatenate([rows[level]["masks"][v][-1] for v in OCCLUSION_VIEWS], axis=-1)[0]
            evaluators[level].update(block_average(occlusion[0], occlusion.shape[1] // soft.shape[0]), soft)
    return rows, {level: evaluators[level].results() for level in PYRAMID_LEVELS}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("weights", nargs="?", help="weights of a full model (default: a fresh one)")
    parser.add_argument("--scenes", type=int, default=8, help="held-out scenes to average over (default 8)")
    args = parser.parse_args()

    print(describe())
    recipe = get_recipe("synthetic")
    _, val_source = recipe_sources(recipe)
    model = build_model("full", recipe.mean_pixel, args.weights)
    dataset = make_dataset(val_source, output_keys=list(model.output))
    batches = []
    for index, (inputs, targets) in zip(range(args.scenes), dataset):
        occlusion = val_source[index][GT_OCCLUSION][None]
        batches.append(({k: inputs[k] for k in IMAGE_KEYS}, targets, occlusion))
    rows, aucs = diagnose(model, batches)
    print(f"\n{'fresh network' if args.weights is None else args.weights}, {len(batches)} held-out scenes")
    print(f"{'level':>5} {'|g| occ':>9} {'|g| sf':>9} {'ratio':>7} {'|dL/dm|':>9}   "
          + "   ".join(f"{v + ' mean/std/slope/AUC':>36}" for v in OCCLUSION_VIEWS))
    for level in PYRAMID_LEVELS:
        row = rows[level]
        occ, sf = np.mean(row["occ"]), np.mean(row["sf"])
        cells = []
        for view in OCCLUSION_VIEWS:
            masks = np.concatenate([m.ravel() for m in row["masks"][view]])
            auc = aucs[level][f"occlusion_auc_{view}"]
            cells.append(f"{masks.mean():9.5f} {masks.std():8.5f} {np.mean(masks * (1 - masks)):7.4f} {auc:7.3f}")
        print(f"{level:>5} {occ:9.2e} {sf:9.2e} {occ / sf:7.3f} {np.mean(row['dmask']):9.2e}   " + "   ".join(cells))


if __name__ == "__main__":
    main()
