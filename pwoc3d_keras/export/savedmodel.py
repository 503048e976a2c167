"""Write PWOC-3D as a TensorFlow SavedModel for TF Serving."""

import keras

from pwoc3d_keras.export.serving import (
    float32_model,
    input_specs,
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
    neither Keras nor this package. Needs the TensorFlow backend; our layers
    compute sizes with tensor ops, so one trace serves every image size.
    """
    import tensorflow as tf

    require_tensorflow("SavedModel export")
    model = float32_model(model)
    archive = keras.export.ExportArchive()
    archive.track(model)

    @tf.function(input_signature=[input_specs()])
    def serve(images):
        return serving_outputs(model, images)

    archive.add_endpoint(SIGNATURE, serve)
    archive.write_out(path, verbose=False)
