"""Run a graph export in a child process on the TensorFlow backend.

Keras fixes its backend at import, so a JAX or PyTorch process cannot trace a
`tf.function` of our model. It saves the model as a backend-agnostic `.keras`
file and this module's `main` (run as `python -m pwoc3d_keras.export`) loads
it with `KERAS_BACKEND=tensorflow` and writes the export.
"""

import argparse
import os
import subprocess
import sys
import tempfile

from pwoc3d_keras.errors import StorageError
from pwoc3d_keras.export.onnx import DEFAULT_OPSET
from pwoc3d_keras.export.writers import GRAPH_FORMATS, write_export
from pwoc3d_keras.io.atomic import is_storage_error
from pwoc3d_keras.models import load_pwoc3d

# Enough of the child's log to show the traceback, not TensorFlow's chatter.
_LOG_TAIL = 4000
# The child's exit status when the storage refused its write; its errno is its last line.
_STORAGE_FAILURE = 3


def export_in_tensorflow(model, path, format, opset=DEFAULT_OPSET):
    """Write `model` at `path` in `format` from a child TensorFlow process.

    Raises StorageError if the disk refused the child's write, RuntimeError
    with the end of the child's output if it failed otherwise.
    """
    with tempfile.TemporaryDirectory(prefix="pwoc3d-export-") as folder:
        model_file = os.path.join(folder, "model.keras")
        model.save(model_file)
        command = [
            sys.executable, "-m", "pwoc3d_keras.export",
            model_file, os.fspath(path), "--format", format, "--opset", str(opset),
        ]
        env = {**os.environ, "KERAS_BACKEND": "tensorflow", "TF_CPP_MIN_LOG_LEVEL": "2"}
        result = subprocess.run(command, env=env, capture_output=True, text=True)
    if result.returncode == _STORAGE_FAILURE:
        raise StorageError(path, OSError(int(result.stderr.split()[-1]), "in the TensorFlow process"))
    if result.returncode != 0:
        log = (result.stdout + result.stderr)[-_LOG_TAIL:]
        raise RuntimeError(
            f"{format} export in the TensorFlow process failed (exit {result.returncode}):\n{log}"
        )


def main(argv=None):
    """Entry point of the child: load MODEL, write the export at OUTPUT."""
    parser = argparse.ArgumentParser(
        prog="python -m pwoc3d_keras.export",
        description="Internal: write a SavedModel or ONNX export on the TensorFlow backend.",
    )
    parser.add_argument("model", help="a model or weights file that load_pwoc3d reads")
    parser.add_argument("output", help="where to write (the caller makes it atomic)")
    parser.add_argument("--format", choices=GRAPH_FORMATS, required=True)
    parser.add_argument("--opset", type=int, default=DEFAULT_OPSET)
    args = parser.parse_args(argv)
    model = load_pwoc3d(args.model)
    try:
        write_export(model, args.output, args.format, args.opset)
    except OSError as error:
        if not is_storage_error(error):
            raise
        print(error.errno, file=sys.stderr)
        return _STORAGE_FAILURE
    return 0
