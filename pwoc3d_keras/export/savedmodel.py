"""Write PWOC-3D as a TensorFlow SavedModel for TF Serving."""

import errno
import os

import keras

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
    archive = keras.export.ExportArchive()
    archive.track(model)

    @tf.function(input_signature=[input_specs(shape=None)])
    def serve(images):
        return serving_outputs(model, checked_images(images))

    archive.add_endpoint(SIGNATURE, serve)
    try:
        archive.write_out(path, verbose=False)
    except tf.errors.ResourceExhaustedError as error:
        # TensorFlow's file writers report a full disk with their own error
        # type, without an errno: made an OSError, it is a StorageError.
        if os.strerror(errno.ENOSPC) not in str(error):
            raise
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path) from error
