"""One thread per TensorFlow operation for the synthetic recipe: set by `train`; once TensorFlow runs, a warning."""

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.large

# TensorFlow fixes its thread pools at its first operation, so the check needs
# a fresh interpreter: pytest's has long started TensorFlow.
_CHILD = textwrap.dedent("""
    import warnings

    import tensorflow as tf

    from pwoc3d_keras.training.recipes import get_recipe
    from pwoc3d_keras.training.threads import set_intra_op_threads
    from pwoc3d_keras.training.trainer import train

    assert tf.config.threading.get_intra_op_parallelism_threads() == 0, "TensorFlow's default is 0: every core"
    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(2, 1), steps_per_epoch=1)
    train(recipe, output_dir={output!r}, variant="basic", epochs=1, run_eagerly=True, verbose=0)
    print("after train", tf.config.threading.get_intra_op_parallelism_threads())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        set_intra_op_threads(2)
    print("warnings", [str(w.message) for w in caught])
    print("after a late call", tf.config.threading.get_intra_op_parallelism_threads())
""")


def test_train_gives_each_operation_one_thread_and_a_late_change_warns(tmp_path):
    env = {**os.environ, "KERAS_BACKEND": "tensorflow", "TF_CPP_MIN_LOG_LEVEL": "3"}
    result = subprocess.run([sys.executable, "-c", _CHILD.format(output=str(tmp_path / "run"))], env=env,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.splitlines()
    assert "after train 1" in lines
    assert "after a late call 1" in lines
    (warned,) = [line for line in lines if line.startswith("warnings")]
    assert "TensorFlow has already started" in warned and "set_intra_op_threads(2)" in warned
