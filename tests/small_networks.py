"""Small PWOC-3D networks for the tests whose point is not the full size.

The same structure as the paper's network at a quarter of its channels
(`PWOC3DConfig.width`): about a tenth of the weights, so building, calling
and training it is several times cheaper. Parity with the authors' outputs,
their checkpoints and export parity keep the full widths.
"""

import keras

from pwoc3d_keras.models import PWOC3D, PWOC3DConfig

SMALL_WIDTH = 0.25

# How a test takes a few training steps most cheaply: eagerly on TensorFlow and
# PyTorch, where tracing or compiling the step costs more than the steps (the
# two mixed-precision fit tests: 51 s eager, 77 s compiled on TensorFlow); compiled
# on JAX, which compiles every eager operation on its own (228 s eager, 76 s compiled).
FEW_STEPS_EAGERLY = keras.backend.backend() != "jax"


def small_config(variant="full", **fields):
    """The `PWOC3DConfig` of `variant` at `SMALL_WIDTH` (or the `width` in `fields`), with other `fields` as given."""
    return PWOC3DConfig(**{"variant": variant, "width": SMALL_WIDTH, **fields})


def small_model(variant="full", **fields):
    """A new small PWOC-3D of `variant` (`small_config`)."""
    return PWOC3D(small_config(variant, **fields))
