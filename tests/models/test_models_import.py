"""`from pwoc3d_keras.models import PWOC3D` loads TensorFlow only on its own backend.

Under JAX and PyTorch, TensorFlow is loaded when an authors' checkpoint is
read or a TensorFlow-only feature is used, not by importing the model. Keras
itself does not import it under those backends; the first check states that
premise, so that the second measures what the package adds.
"""

import os
import subprocess
import sys

import pytest

_REPORT = "import sys; {statement}; print('tensorflow' in sys.modules)"


def _loads_tensorflow(backend, *statements):
    """Run `statements` in one process; after each, whether TensorFlow is loaded."""
    env = {**os.environ, "KERAS_BACKEND": backend}
    code = "; ".join(_REPORT.format(statement=statement) for statement in statements)
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return [line == "True" for line in result.stdout.split()[-len(statements):]]


@pytest.mark.parametrize("backend", ["jax", "torch"])
def test_importing_the_model_does_not_load_tensorflow(backend):
    assert _loads_tensorflow(backend, "import keras", "from pwoc3d_keras.models import PWOC3D, load_pwoc3d") == [
        False, False]


def test_reading_a_checkpoint_does_load_it(recipe_checkpoint):
    prefix = recipe_checkpoint("noocc")
    assert _loads_tensorflow("jax", f"from pwoc3d_keras.models.checkpoint import read_checkpoint; "
                                    f"read_checkpoint({prefix!r})") == [True]
