"""Export PWOC-3D for serving: a TensorFlow SavedModel, an ONNX file or a `.keras` file.

Design. The SavedModel and the ONNX file are both TensorFlow graphs traced
from one `tf.function` (see `serving`), whatever backend the caller runs:

- TensorFlow backend: traced in-process, once (the SavedModel through
  `tf.saved_model.save` of that one trace, ONNX through
  `tf2onnx.convert.from_function`).
- JAX or PyTorch backend: the model is saved as a backend-agnostic `.keras`
  file and a child process, `KERAS_BACKEND=tensorflow python -m
  pwoc3d_keras.export`, loads it and writes the export. JAX could export
  through jax2tf, but only with symbolic (polymorphic) batch, height and width,
  which our size arithmetic (`network_size` keeps static sizes as Python
  ints) and the warp's gathers would have to be proven against; PyTorch has
  no SavedModel path at all, and `torch.onnx` traces fixed shapes. One path
  gives one graph, identical across backends and tested once; the cost is a
  TensorFlow start-up and a model load in the child.
- `.keras` is backend-agnostic and written in-process (`model.save`).

An export computes in the dtype policy asked for (float32 by default; the
warps, cost volumes and the graph's inputs and outputs are float32 under every
policy, see docs/precision.md; ONNX takes no bfloat16), and is written to a
temporary file or folder beside the output and renamed into place only when
complete.
"""

from pwoc3d_keras.export.exporter import export_pwoc3d
from pwoc3d_keras.export.writers import FORMATS

__all__ = ["FORMATS", "export_pwoc3d"]
