"""The `pwoc3d` command keeps TensorFlow's C++ start-up lines off stderr unless asked for INFO."""

import os
import pathlib
import subprocess
import sys

import pytest

from pwoc3d_keras.cli.tensorflow_logs import START_UP_MARKERS

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]


def _weights_list_stderr(**env):
    environment = {key: value for key, value in os.environ.items() if key != "TF_CPP_MIN_LOG_LEVEL"}
    # `pwoc3d weights list` loads TensorFlow on this backend (through Keras); `--help` does not.
    environment.update(env, KERAS_BACKEND="tensorflow")
    result = subprocess.run([sys.executable, "-m", "pwoc3d_keras.cli", "weights", "list"], cwd=REPO_ROOT,
                            env=environment, capture_output=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert b"kitti" in result.stdout
    return result.stderr


@pytest.mark.large
def test_a_command_prints_no_start_up_lines():
    asked = _weights_list_stderr(TF_CPP_MIN_LOG_LEVEL="0")
    if not any(marker in asked for marker in START_UP_MARKERS):
        pytest.skip("this TensorFlow prints no start-up lines, even when asked for INFO")
    quiet = _weights_list_stderr()
    assert not any(marker in quiet for marker in START_UP_MARKERS), quiet.decode()
