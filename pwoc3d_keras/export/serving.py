"""What a served PWOC-3D takes and returns, shared by the SavedModel and ONNX writers.

Both formats are traced from the same TensorFlow function so that their
inputs and outputs have the same names and meaning:

- inputs "left_t0", "right_t0", "left_t1", "right_t1", each float32
  (batch, height, width, 3) RGB in [0, 1], every axis but the channels
  dynamic (height and width >= 64, the four images of one size);
- outputs "scene_flow" (batch, height, width, 4) u, v, d0, d1 in pixels and,
  for the full variant, "occlusion" (batch, h64 / 4, w64 / 4, 3), the soft
  visibility masks (1 = visible) of right t, left t+1 and right t+1. The
  multi-scale estimates are training outputs and are left out.

Inputs and outputs are float32 under every dtype policy (the model's
preprocessing and outputs are float32 layers).
"""

import keras

from pwoc3d_keras.constants import SIZE_MULTIPLE
from pwoc3d_keras.contract import IMAGE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.models import PWOC3D


def require_tensorflow(what):
    """Raise unless Keras runs on TensorFlow: the writers trace `tf.function`s."""
    if keras.backend.backend() != "tensorflow":
        raise PWOC3DError(
            f"{what} needs the TensorFlow backend, this process runs "
            f"{keras.backend.backend()!r}; use pwoc3d_keras.export.export_pwoc3d, "
            "which runs it in a TensorFlow process"
        )


# What each image is; the graph is traced for it.
IMAGE_SHAPE = (None, None, None, 3)


def input_specs(shape=IMAGE_SHAPE):
    """One `tf.TensorSpec` per image, named after it: by default dynamic batch and size.

    `shape=None` leaves the rank open too, for a graph that checks it itself
    (`checked_images`): TensorFlow takes a signature's shapes as given and
    does not check them when it is called.
    """
    import tensorflow as tf

    return {key: tf.TensorSpec(shape, tf.float32, name=key) for key in IMAGE_KEYS}


def checked_images(images):
    """`images` (a dict keyed by IMAGE_KEYS), passed on only once they satisfy what PWOC-3D takes.

    Graph-side checks, for servers that call the graph without the Python
    model's own: each image (batch, height, width, 3), the four of one batch
    and size, a batch of at least one, height and width of at least
    `SIZE_MULTIPLE`. A call that breaks one fails with an InvalidArgumentError
    whose message says which. `images` may be of unknown rank
    (`input_specs(shape=None)`); the result has `IMAGE_SHAPE`.
    """
    import tensorflow as tf

    # "Shape of tensor right_t1 [64,64,3] is not compatible with expected shape
    # [?,?,?,3]" for a wrong rank or channel count; from here on the graph
    # knows the shape it was checked to have.
    images = {key: tf.ensure_shape(images[key], IMAGE_SHAPE, name=key) for key in IMAGE_KEYS}
    reference = tf.shape(images[IMAGE_KEYS[0]])
    checks = [
        tf.debugging.assert_equal(
            tf.shape(images[key])[:3], reference[:3],
            message=f"the four images must have the same batch, height and width; {key} differs from {IMAGE_KEYS[0]}")
        for key in IMAGE_KEYS[1:]
    ]
    checks += [
        tf.debugging.assert_positive(reference[0], message="the batch is empty: give at least one sample"),
        tf.debugging.assert_greater_equal(reference[1:3], SIZE_MULTIPLE,
                                          message=f"height and width must be at least {SIZE_MULTIPLE} pixels"),
    ]
    with tf.control_dependencies(checks):
        return {key: tf.identity(images[key]) for key in IMAGE_KEYS}


def require_pwoc3d(model):
    """Raise unless `model` is a PWOC3D: the served outputs are PWOC-3D's."""
    if not isinstance(model, PWOC3D):
        raise PWOC3DError(f"can only export a PWOC3D model, got {type(model).__name__}")


def serving_outputs(model, images):
    """The outputs a server returns for `images` (a dict keyed by IMAGE_KEYS)."""
    outputs = model(images, training=False)
    keys = (PRED_SCENE_FLOW, PRED_OCCLUSION) if model.pwoc3d_config.occlusion else (PRED_SCENE_FLOW,)
    return {key: outputs[key] for key in keys}
