"""Why training from scratch did not learn to match: what a fresh network feeds its estimators.

Prints, for a fresh PWOC-3D (TensorFlow backend) on rendered synthetic scenes:

1. per pyramid level, the rms of the three cost volumes and of the left-t
   features concatenated beside them in the scene flow estimator's input;
2. the share of the feature pyramid's gradient (authors' multi-scale loss)
   that flows through the cost volumes, in all and per level (the gradient
   with the cost volumes' inputs cut by `stop_gradient`, subtracted from the
   full one);
3. how informative the level-2..4 1D cost volumes are: winner-take-all
   disparity within 1 level pixel of the ground truth, on all pixels and on
   those with disparity > 2 level pixels (the near objects).

Run it on a checkout before and after a change of the initialisation or of
the cost-volume scale to compare:

    python benchmarks/learning_diagnosis.py [--variant fpn] [--scenes 4]
"""

import argparse
import os

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import keras  # noqa: E402
import numpy as np  # noqa: E402
import tensorflow as tf  # noqa: E402

from machine import describe  # noqa: E402
from pwoc3d_keras.constants import PYRAMID_LEVELS  # noqa: E402
from pwoc3d_keras.contract import IMAGE_KEYS, MULTISCALE_KEYS  # noqa: E402
from pwoc3d_keras.data.synthetic import SyntheticScenes  # noqa: E402
from pwoc3d_keras.layers import cost_volume  # noqa: E402
from pwoc3d_keras.layers.preprocessing import resize_bilinear  # noqa: E402
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig  # noqa: E402
from pwoc3d_keras.models.pwoc3d import WARPED  # noqa: E402
from pwoc3d_keras.training.losses import multiscale_loss  # noqa: E402
from pwoc3d_keras.training.pipeline import make_dataset  # noqa: E402

HEIGHT, WIDTH = 128, 256


def rms(x):
    return float(np.sqrt(np.mean(np.square(np.asarray(x, np.float64)))))


def activation_scales(model, images):
    names = [f"cost_volume_{key}_{level}" for level in PYRAMID_LEVELS for key, _ in WARPED]
    layers = [model.get_layer(name) for name in names]
    probe = keras.Model(model.input, [layer.output for layer in layers] + [layers[0].input[0]] + [
        model.get_layer(f"cost_volume_right_t0_{level}").input[0] for level in PYRAMID_LEVELS[1:]
    ])
    outputs = probe(images)
    volumes, features = outputs[: len(names)], outputs[len(names):]
    print("level | cost volume rms (right t, left t+1, right t+1) | left-t feature rms | ratio")
    for index, level in enumerate(PYRAMID_LEVELS):
        three = [rms(volumes[3 * index + k]) for k in range(3)]
        feature = rms(features[index])
        print(f"{level:5d} | {three[0]:.2e} {three[1]:.2e} {three[2]:.2e} | {feature:.2e} | {np.mean(three) / feature:.1e}")


class _CutCostVolumes:
    """Within the block, `stop_gradient` on the inputs of the cost volumes of `levels`."""

    def __init__(self, levels):
        self.levels = set(levels)

    def __enter__(self):
        self.call = cost_volume.CostVolume.call
        levels, call = self.levels, self.call

        def cut(layer, inputs):
            if int(layer.name.rsplit("_", 1)[1]) in levels:
                inputs = [keras.ops.stop_gradient(x) for x in inputs]
            return call(layer, inputs)

        cost_volume.CostVolume.call = cut

    def __exit__(self, *exc):
        cost_volume.CostVolume.call = self.call


def gradient_through_cost_volumes(model, inputs, targets):
    losses, weights = multiscale_loss("authors")
    pyramid = model.get_layer("feature_pyramid_network").trainable_weights

    def gradient(levels):
        with _CutCostVolumes(levels):
            with tf.GradientTape() as tape:
                outputs = model(inputs, training=True)
                loss = sum(weights[key] * losses[key](targets[key], outputs[key]) for key in MULTISCALE_KEYS)
        return np.concatenate([g.numpy().ravel() for g in tape.gradient(loss, pyramid)])

    full = gradient(())
    norm = np.linalg.norm(full)
    through = np.linalg.norm(full - gradient(PYRAMID_LEVELS))
    print(f"feature pyramid gradient norm {norm:.3e}; through the cost volumes {through:.3e} ({through / norm:.1%})")
    for level in PYRAMID_LEVELS:
        part = np.linalg.norm(full - gradient((level,)))
        print(f"  through level {level}'s: {part:.3e} ({part / norm:.1%})")


def winner_take_all(model, scenes):
    levels = (2, 3, 4)
    probe = keras.Model(model.input, [model.get_layer(f"cost_volume_right_t0_{level}").output for level in levels])
    print("level | WTA disparity within 1 px: all pixels (zero disparity: same) | pixels with d > 2 px: WTA (their share)")
    errors = {level: [] for level in levels}
    for index in range(len(scenes)):
        sample = scenes[index]
        volumes = probe({key: sample[key][None] for key in IMAGE_KEYS})
        for level, volume in zip(levels, volumes):
            volume = keras.ops.convert_to_numpy(volume)[0]
            size = volume.shape[:2]
            disparity = keras.ops.convert_to_numpy(resize_bilinear(sample["scene_flow"][None, ..., 2:3], size))
            disparity = disparity[0, ..., 0] / 2**level
            inside = disparity < volume.shape[-1] - 0.5
            wta = np.argmax(volume, axis=-1)
            errors[level].append(np.stack([np.abs(wta - disparity)[inside], disparity[inside]]))
    for level in levels:
        error, disparity = np.concatenate(errors[level], axis=1)
        near = disparity > 2
        near_hits = f"{np.mean(error[near] < 1):.0%}" if near.any() else "-"
        print(f"{level:5d} | {np.mean(error < 1):.0%} ({np.mean(disparity < 1):.0%}) | {near_hits} ({near.mean():.0%})")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", default="fpn", choices=("basic", "fpn", "full"))
    parser.add_argument("--scenes", type=int, default=4, help="rendered scenes for the WTA check (default 4)")
    args = parser.parse_args()
    print(f"{describe()}, TensorFlow {tf.__version__}, Keras {keras.__version__}")
    keras.utils.set_random_seed(0)
    model = PWOC3D(PWOC3DConfig(variant=args.variant))
    scenes = SyntheticScenes(args.scenes, HEIGHT, WIDTH, seed=5)
    inputs, targets = next(iter(make_dataset(scenes, batch_size=2, output_keys=list(model.output))))
    print(f"\n1. scales, fresh {args.variant} network, {HEIGHT}x{WIDTH}")
    activation_scales(model, inputs)
    print("\n2. gradient")
    gradient_through_cost_volumes(model, inputs, targets)
    print("\n3. winner-take-all on the 1D cost volumes")
    winner_take_all(model, scenes)


if __name__ == "__main__":
    main()
