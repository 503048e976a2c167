"""Training on several devices (issue 9): two replicas give the weights of one device; what cannot be
distributed is refused with its reason.

The two-device checks run `distributed_child.py` in fresh interpreters: the
device count (two logical CPUs, XLA's host device count) must be set before
the backend starts.
"""

import contextlib
import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.training.callbacks import BEST_WEIGHTS, TRAINING_LOG
from pwoc3d_keras.training.distribution import Distribution, make_distribution

CHILD = os.path.join(os.path.dirname(__file__), "distributed_child.py")
# Of each weight's largest |value|, after three SGD steps. Measured worst:
# 4.2e-4 (TensorFlow, two logical CPUs: a level-4 bias that starts at zero, so
# its value is its few updates, summed in another order) and 1.1e-6 (JAX, two
# host devices); the median weight differs by 5e-6 and 8e-8.
SAME_WEIGHTS = 1e-3
# Each engine on two devices of this CPU: two logical TensorFlow CPUs, two XLA host devices.
TWO_REPLICAS = pytest.mark.parametrize("distribute, backend, flags", [
    ("mirrored", "tensorflow", None),
    ("data-parallel", "jax", "--xla_force_host_platform_device_count=2"),
])


def _environment(**variables):
    env = {key: value for key, value in os.environ.items() if key not in ("TF_CONFIG", "XLA_FLAGS")}
    env.update(variables, TF_CPP_MIN_LOG_LEVEL="2", PYTHONUNBUFFERED="1")
    return env


def test_an_unknown_distribution_is_named():
    with pytest.raises(PWOC3DError, match=r"unknown distribution 'horovod'; choose one of \('none', 'mirrored'"):
        make_distribution("horovod")


def test_a_distribution_of_another_backend_names_the_one_it_needs():
    with pytest.raises(PWOC3DError, match=r"--distribute data-parallel needs the jax backend \(KERAS_BACKEND=jax\); "
                                          r"this process runs tensorflow"):
        make_distribution("data-parallel")


def test_the_pytorch_backend_refuses_to_distribute_rather_than_train_on_one_device():
    code = "from pwoc3d_keras.training.distribution import make_distribution; make_distribution('mirrored')"
    result = subprocess.run([sys.executable, "-c", code], env=_environment(KERAS_BACKEND="torch"),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    assert "--distribute mirrored is not available under the PyTorch backend" in result.stderr


def test_tensorflow_multi_worker_is_refused_with_the_keras_defect_and_the_way_around_it():
    with pytest.raises(PWOC3DError, match=r"keras-team/keras#20585\); train on the GPUs of one host"):
        make_distribution("multi-worker")


def test_the_global_batch_must_split_over_the_replicas():
    distribution = Distribution("mirrored", 2, contextlib.nullcontext)
    distribution.check_batch_size(4)
    with pytest.raises(PWOC3DError, match="runs 2 replicas; the batch size .* must be a multiple of 2, got 3"):
        distribution.check_batch_size(3)


def test_jax_over_several_processes_is_refused_rather_than_run_apart():
    code = "from pwoc3d_keras.training.distribution import make_distribution; make_distribution('data-parallel')"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            env=_environment(KERAS_BACKEND="jax", KERAS_DISTRIBUTION_NUM_PROCESSES="2"))
    assert result.returncode != 0
    assert "data-parallel over 2 processes (KERAS_DISTRIBUTION_NUM_PROCESSES) is not supported yet" in result.stderr


def _run_child(mode, distribute, backend, flags, folder):
    env = _environment(KERAS_BACKEND=backend, **({"XLA_FLAGS": flags} if flags else {}))
    result = subprocess.run([sys.executable, CHILD, mode, distribute, str(folder)], env=env,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]


@TWO_REPLICAS
def test_two_replicas_give_the_weights_of_one_device(tmp_path, distribute, backend, flags):
    _run_child("compare", distribute, backend, flags, tmp_path)
    figures = json.loads((tmp_path / "compare.json").read_text())
    assert figures["replicas"] == 2
    trained = [path for path in figures["moved"] if "mean_pixel" not in path]
    assert np.median([figures["moved"][path] for path in trained]) > 1e-3, "the steps moved no weight"
    worst = max(figures["difference"], key=figures["difference"].get)
    assert figures["difference"][worst] < SAME_WEIGHTS, (worst, figures["difference"][worst])


@TWO_REPLICAS
def test_train_runs_on_two_replicas_and_validates_a_frame_on_each(tmp_path, distribute, backend, flags):
    _run_child("train", distribute, backend, flags, tmp_path)
    with open(tmp_path / "run" / TRAINING_LOG) as f:
        rows = list(csv.DictReader(f))
    assert [int(row["epoch"]) for row in rows] == [0, 1]
    assert all(np.isfinite(float(row["val_loss"])) for row in rows)
    assert (tmp_path / "run" / BEST_WEIGHTS).is_file()
