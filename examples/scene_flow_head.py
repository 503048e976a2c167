"""PWOC-3D as a layer inside your own Keras model: a "moving object" head on its scene flow.

The user model takes the four images, runs `PWOC3DLayer` to get the scene
flow (batch, height, width, 4) u, v, d0, d1 in pixels, and adds a small
convolutional head that maps it to a per-pixel probability (batch, height,
width, 1) that the pixel belongs to an independently moving object. It is
trained with `fit` on the built-in synthetic scenes, whose `object_map`
marks the moving planes, then saved as `.keras` and loaded back.

The PWOC-3D layer is frozen by default (`trainable_pwoc3d=False`): only the
head learns, and the layer runs in inference mode. Pass
`--trainable-pwoc3d` to fine-tune the whole network end to end; pass
`--weights` to start from trained PWOC-3D weights (any format
`load_pwoc3d` reads) instead of a random initialisation.

    python examples/scene_flow_head.py --steps 2 --height 64 --width 128 -o moving_objects.keras
"""

import argparse

import keras
import numpy as np

from pwoc3d_keras.constants import ESTIMATE_SCALE
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.synthetic import SyntheticScenes
from pwoc3d_keras.models import PWOC3DConfig, PWOC3DLayer, load_pwoc3d


def build_moving_object_model(config=None, trainable_pwoc3d=False, weights=None):
    """The four images -> moving-object probability `(batch, height, width, 1)`.

    Args:
        config: the `PWOC3DConfig` of the embedded network (default: full).
        trainable_pwoc3d: False freezes PWOC-3D so that only the head trains.
        weights: optional path of PWOC-3D weights to start from.
    """
    inputs = {key: keras.Input(shape=(None, None, 3), name=key) for key in IMAGE_KEYS}
    pwoc3d = PWOC3DLayer(config or PWOC3DConfig(), name="pwoc3d")
    if weights is not None:
        pwoc3d.network.set_weights(load_pwoc3d(weights).get_weights())
    # Freezing a layer also freezes every layer of the network inside it.
    pwoc3d.trainable = trainable_pwoc3d
    scene_flow = pwoc3d(inputs)
    # The network's own unit (pixels / 20) keeps the head's inputs near 1.
    x = keras.layers.Rescaling(1.0 / ESTIMATE_SCALE, name="flow_units")(scene_flow)
    x = keras.layers.Conv2D(16, 3, padding="same", activation="relu", name="head_conv1")(x)
    x = keras.layers.Conv2D(16, 3, padding="same", activation="relu", name="head_conv2")(x)
    probability = keras.layers.Conv2D(1, 1, activation="sigmoid", name="moving_object")(x)
    return keras.Model(inputs, probability, name="moving_object_model")


def synthetic_batch(num_samples, height, width, seed=0):
    """Inputs dict `{key: (num_samples, height, width, 3)}` and targets `(num_samples, height, width, 1)`."""
    scenes = SyntheticScenes(num_samples, height=height, width=width, seed=seed)
    samples = list(scenes)
    inputs = {key: np.stack([sample[key] for sample in samples]) for key in IMAGE_KEYS}
    targets = np.stack([sample["object_map"] for sample in samples])[..., None]
    return inputs, targets


def train(model, inputs, targets, steps=2, learning_rate=1e-3):
    """Compile and fit `model` for `steps` steps of batch 1; return the Keras `History`."""
    model.compile(optimizer=keras.optimizers.Adam(learning_rate), loss="binary_crossentropy")
    count = len(targets)
    index = np.arange(steps) % count
    return model.fit({key: value[index] for key, value in inputs.items()}, targets[index],
                     batch_size=1, epochs=1, shuffle=False, verbose=0)


def save_and_reload(model, path):
    """Save `model` as `.keras` at `path` and load it back (PWOC3DLayer is registered, no custom_objects)."""
    model.save(path)
    return keras.saving.load_model(path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2, help="training steps (batch 1)")
    parser.add_argument("--height", type=int, default=64, help="image height, at least 64")
    parser.add_argument("--width", type=int, default=128, help="image width, at least 64")
    parser.add_argument("--variant", default="full", choices=("full", "fpn", "basic"), help="PWOC-3D variant")
    parser.add_argument("--weights", help="PWOC-3D weights to start from (default: random)")
    parser.add_argument("--trainable-pwoc3d", action="store_true", help="fine-tune PWOC-3D too")
    parser.add_argument("-o", "--output", default="moving_objects.keras", help="where to save the model")
    args = parser.parse_args(argv)

    model = build_moving_object_model(PWOC3DConfig(variant=args.variant), args.trainable_pwoc3d, args.weights)
    inputs, targets = synthetic_batch(2, args.height, args.width)
    history = train(model, inputs, targets, args.steps)
    reloaded = save_and_reload(model, args.output)
    first = {key: value[:1] for key, value in inputs.items()}
    difference = np.max(np.abs(model.predict(first, verbose=0) - reloaded.predict(first, verbose=0)))
    print(f"loss {history.history['loss'][-1]:.4f}; saved {args.output}; "
          f"largest difference after reloading {difference:g}")


if __name__ == "__main__":
    main()
