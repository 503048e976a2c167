"""`export_pwoc3d`: check, load, write in a temporary place, rename."""

import os
import tempfile

import keras

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.export.onnx import DEFAULT_OPSET, ONNX_POLICIES
from pwoc3d_keras.export.paths import atomic_directory, check_output
from pwoc3d_keras.export.quantization import QUANTIZATIONS, quantize_int8, require_onnxruntime
from pwoc3d_keras.export.serving import require_pwoc3d
from pwoc3d_keras.export.tensorflow_process import export_in_tensorflow
from pwoc3d_keras.export.writers import FORMATS, GRAPH_FORMATS, write_export
from pwoc3d_keras.io.atomic import atomic_path, check_output_folder
from pwoc3d_keras.io.folder_lock import folder_lock
from pwoc3d_keras.models import load_pwoc3d
from pwoc3d_keras.models.loading import with_dtype_policy


def _check_request(output, format, dtype_policy, quantize):
    if format not in FORMATS:
        raise PWOC3DError(f"format must be one of {FORMATS}, got {format!r}")
    if format == "keras" and not output.endswith(".keras"):
        raise PWOC3DError(f"a Keras model file must end in .keras, got {output}")
    if format == "onnx" and dtype_policy not in ONNX_POLICIES:
        raise PWOC3DError(f"ONNX export computes in float32 or float16 (policies {', '.join(ONNX_POLICIES)}), not "
                          f"{dtype_policy!r}: ONNX's Conv takes no bfloat16 tensors and onnxruntime rejects such "
                          "a graph; export a SavedModel for bfloat16")
    if quantize is not None:
        if quantize not in QUANTIZATIONS:
            raise PWOC3DError(f"quantize must be one of {QUANTIZATIONS} or None, got {quantize!r}")
        if format != "onnx" or dtype_policy != "float32":
            raise PWOC3DError(f"{quantize} quantization is for ONNX exports from float32 "
                              f"(--format onnx --precision float32), not {format} in {dtype_policy}")
        require_onnxruntime()


def export_pwoc3d(source, output, format="saved_model", overwrite=False,
                  opset=None, verbose=True, dtype_policy="float32", quantize=None):
    """Export PWOC-3D as a SavedModel folder, an ONNX file or a `.keras` file.

    Args:
        source: a `PWOC3D` model, or a path `load_pwoc3d` reads (`.keras`,
            `.weights.h5`, an authors' checkpoint).
        output: the folder (SavedModel) or file to write.
        format: "saved_model", "onnx" or "keras".
        overwrite: replace an existing `output`; it is replaced only once
            the new export is complete.
        opset: ONNX opset version; None for `onnx.DEFAULT_OPSET`.
        verbose: show a progress bar.
        dtype_policy: the policy the exported graph computes in, "float32",
            "mixed_bfloat16" or "mixed_float16" (ONNX: not "mixed_bfloat16");
            its inputs and outputs are float32 under every policy.
        quantize: None, or "int8" for an ONNX file whose convolutions compute
            in int8, calibrated on synthetic scenes (`export.quantization`;
            needs onnxruntime and the float32 policy).

    The SavedModel and ONNX graphs are traced with the TensorFlow backend;
    under JAX or PyTorch that happens in a child TensorFlow process (see the
    package docstring). Raises FileExistsError for an existing `output`
    without `overwrite`, FileNotFoundError for missing weights, PWOC3DError
    for a bad request or while another export writes into the output's
    folder; nothing is written in those cases.
    """
    output = os.fspath(output)
    _check_request(output, format, dtype_policy, quantize)
    check_output(output, overwrite, folder=format == "saved_model")
    check_output_folder(os.path.dirname(os.path.abspath(output)), "the folder of the output")
    progress = keras.utils.Progbar(2, verbose=int(verbose), unit_name="step")
    model = source if isinstance(source, keras.Model) else load_pwoc3d(source)
    require_pwoc3d(model)
    model = with_dtype_policy(model, dtype_policy)
    progress.update(1)
    in_child = format in GRAPH_FORMATS and keras.backend.backend() != "tensorflow"
    write = export_in_tensorflow if in_child else write_export
    atomic = atomic_directory if format == "saved_model" else atomic_path
    # One export at a time into a folder: checked again under the lock, since
    # another one may have written `output` while this one loaded the model.
    with folder_lock(os.path.dirname(os.path.abspath(output)), "pwoc3d export -o"):
        check_output(output, overwrite, folder=format == "saved_model")
        with atomic(output) as tmp:
            opset = DEFAULT_OPSET if opset is None else opset
            if quantize is None:
                write(model, tmp, format, opset)
            else:
                with tempfile.TemporaryDirectory(prefix="pwoc3d-int8-") as folder:
                    float_path = os.path.join(folder, "float32.onnx")
                    write(model, float_path, format, opset)
                    quantize_int8(float_path, tmp)
    progress.update(2)
    return output
