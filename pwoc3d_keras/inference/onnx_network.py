"""A PWOC-3D ONNX export run by onnxruntime, without Keras or a Keras backend.

`pwoc3d export --format onnx` (float32, float16 or `--quantize int8`) writes
a graph that takes the four images by name, (batch, height, width, 3) float32
in [0, 1] of any size of at least 64x64, and returns "scene_flow" (and
"occlusion" for the full variant), as the Keras model does. `OnnxNetwork` is
what `Predictor` and `pwoc3d predict` call in place of a Keras model for such
a file: the process then imports neither Keras nor TensorFlow, JAX or
PyTorch, which is most of a Keras command's start (docs/inference.md, "One
frame from the command line").
"""

import os

import numpy as np

from pwoc3d_keras.contract import IMAGE_KEYS, PRED_SCENE_FLOW
from pwoc3d_keras.errors import PWOC3DError

RUNTIME = "onnxruntime"


class OnnxNetwork:
    """The network of the ONNX file at `path`, on onnxruntime's CPU provider.

    Calling it with a dict of IMAGE_KEYS arrays, each (batch, height, width, 3),
    returns a dict of NumPy arrays keyed by `output_keys`. `threads` is
    onnxruntime's intra-op thread count (None: its default, one per core).
    Raises FileNotFoundError for a missing file, PWOC3DError naming the file
    when onnxruntime cannot read it or when its inputs and outputs are not
    PWOC-3D's.
    """

    def __init__(self, path, threads=None):
        try:
            import onnxruntime
        except ImportError:
            raise PWOC3DError(f"running the ONNX file {path} needs onnxruntime: pip install onnxruntime") from None
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise FileNotFoundError(f"ONNX file not found: {path}")
        options = onnxruntime.SessionOptions()
        if threads is not None:
            options.intra_op_num_threads = threads
        try:
            self._session = onnxruntime.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        except Exception as error:  # noqa: BLE001 - onnxruntime raises its own unexported error types
            raise PWOC3DError(f"{path} is not an ONNX file onnxruntime can run: {error}") from None
        inputs = [node.name for node in self._session.get_inputs()]
        self.output_keys = tuple(node.name for node in self._session.get_outputs())
        if sorted(inputs) != sorted(IMAGE_KEYS) or PRED_SCENE_FLOW not in self.output_keys:
            raise PWOC3DError(f"{path} is not a PWOC-3D export: it takes {inputs} and returns "
                              f"{list(self.output_keys)}; PWOC-3D takes {list(IMAGE_KEYS)} and returns "
                              f"{PRED_SCENE_FLOW!r} (pwoc3d export --format onnx writes one)")
        self.path = path
        # The file is its weights and a graph of a few MB: a bound on the weights' memory.
        self.weight_bytes = os.path.getsize(path)

    def __call__(self, inputs):
        feeds = {key: np.ascontiguousarray(inputs[key], dtype=np.float32) for key in IMAGE_KEYS}
        return dict(zip(self.output_keys, self._session.run(list(self.output_keys), feeds)))

    def __repr__(self):
        return f"OnnxNetwork({self.path!r})"
