"""Write PWOC-3D as a TensorFlow SavedModel for TF Serving."""

import errno
import os

from pwoc3d_keras.export.serving import (
    checked_images,
    input_specs,
    require_pwoc3d,
    require_tensorflow,
    serving_outputs,
)

SIGNATURE = "serving_default"


def write_saved_model(model, path):
    """Write `model` (a PWOC3D) as a SavedModel into the empty or absent folder `path`.

    The one signature, "serving_default", takes the four images by name and
    returns "scene_flow" (and "occlusion" for the full variant), see
    `pwoc3d_keras.export.serving`. The folder is self-contained:
    `tf.saved_model.load(path).signatures["serving_default"](**images)` needs
    neither Keras nor this package, and it refuses images that PWOC-3D does
    not take (`serving.checked_images`). The graph computes in the model's dtype
    policy (its convolutions in bfloat16 or float16 under a mixed one). Needs
    the TensorFlow backend; our layers
    compute sizes with tensor ops, so one trace serves every image size.
    Raises OSError (ENOSPC) when the disk is full.
    """
    import tensorflow as tf

    require_tensorflow("SavedModel export")
    require_pwoc3d(model)
    serve = tf.function(lambda images: serving_outputs(model, checked_images(images)),
                        input_signature=[input_specs(shape=None)], autograph=False)
    # The signature is given as the one concrete function it is: tf.saved_model
    # then writes that trace. Given the tf.function (as keras.export.ExportArchive
    # attaches it), saving traces the whole network again, and tracking the
    # Keras model traces each of its functional parts' default signatures too.
    root = tf.Module()
    root.model_variables = [variable.value for variable in model.variables]
    signatures = {SIGNATURE: serve.get_concrete_function()}
    try:
        tf.saved_model.save(root, os.fspath(path), signatures=signatures)
    except tf.errors.ResourceExhaustedError as error:
        # TensorFlow's file writers report a full disk with their own error
        # type, without an errno: made an OSError, it is a StorageError.
        if os.strerror(errno.ENOSPC) not in str(error):
            raise
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path) from error
