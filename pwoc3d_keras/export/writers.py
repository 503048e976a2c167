"""One writer per export format."""

from pwoc3d_keras.export.onnx import DEFAULT_OPSET, write_onnx
from pwoc3d_keras.export.savedmodel import write_saved_model

FORMATS = ("saved_model", "onnx", "keras")
# Formats that are TensorFlow graphs: traced with the TensorFlow backend only.
GRAPH_FORMATS = ("saved_model", "onnx")


def write_export(model, path, format, opset=DEFAULT_OPSET):
    """Write `model` at `path` (a folder for "saved_model", else a file), no atomicity."""
    if format == "saved_model":
        write_saved_model(model, path)
    elif format == "onnx":
        write_onnx(model, path, opset)
    else:
        model.save(path)
