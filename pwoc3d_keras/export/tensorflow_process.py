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

from pwoc3d_keras.export.onnx import DEFAULT_OPSET
from pwoc3d_keras.export.writers import GRAPH_FORMATS, write_export
from pwoc3d_keras.models import load_pwoc3d

# Enough of the child's log to show the traceback, not TensorFlow's chatter.
_LOG_TAIL = 4000


def export_in_tensorflow(model, path, format, opset=DEFAULT_OPSET):
    """Write `model` at `path` in `format` from a child TensorFlow process.

    Raises RuntimeError with the end of the child's output if it fails.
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
    write_export(load_pwoc3d(args.model), args.output, args.format, args.opset)
    return 0
