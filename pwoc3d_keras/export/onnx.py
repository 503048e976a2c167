"""Write PWOC-3D as an ONNX model through tf2onnx."""

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.export.serving import (
    input_specs,
    require_pwoc3d,
    require_tensorflow,
    serving_outputs,
)
from pwoc3d_keras.layers.cost_volume import cost_volume_form

# Opset 17 is read by every onnxruntime since 1.11 and by TensorRT 8.5+.
DEFAULT_OPSET = 17
# ONNX's Conv takes float16 but no bfloat16 tensors: tf2onnx writes a bfloat16
# graph that onnxruntime then rejects as invalid (measured, onnxruntime 1.32).
ONNX_POLICIES = ("float32", "mixed_float16")


def write_onnx(model, path, opset=DEFAULT_OPSET):
    """Write `model` (a PWOC3D) as an ONNX file at `path`.

    The graph is converted from the same TensorFlow function as the
    SavedModel (`tf2onnx.convert.from_function`; tf2onnx's `from_keras` does
    not understand Keras 3 models). Inputs are named after the images, with
    dynamic batch, height and width; outputs "scene_flow" (and "occlusion"),
    see `pwoc3d_keras.export.serving`; the convolutions compute in the model's
    policy, one of `ONNX_POLICIES`; the cost volumes are computed in their
    stacked form (`pwoc3d_keras.layers.cost_volume.cost_volume_form`). Needs
    the TensorFlow backend.
    """
    import tensorflow as tf
    import tf2onnx

    require_tensorflow("ONNX export")
    require_pwoc3d(model)
    specs = input_specs()
    # tf2onnx names the ONNX inputs after positional placeholders, so the
    # images are passed one by one in IMAGE_KEYS order rather than as a dict.
    signature = [specs[key] for key in IMAGE_KEYS]

    @tf.function(input_signature=signature)
    def serve(*images):
        return serving_outputs(model, dict(zip(IMAGE_KEYS, images)))

    # The sliced cost volumes take tf2onnx three times as long and run no faster in onnxruntime.
    with cost_volume_form("stacked"):
        tf2onnx.convert.from_function(serve, input_signature=signature, opset=opset, output_path=path)
