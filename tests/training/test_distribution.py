"""Training on several devices (issue 9): two replicas give the weights of one device, only the chief
writes, a killed two-process run resumes from its backup; what cannot be distributed is refused.

The multi-device checks run `distributed_child.py` in fresh interpreters: the
device count (two logical CPUs, XLA's host device count) and the processes
(KERAS_DISTRIBUTION_*) must be set before the backend starts.
"""

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time

import keras
import numpy as np
import pytest

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.training import backup
from pwoc3d_keras.training.callbacks import BACKUP_FOLDER, BEST_RECORD, BEST_WEIGHTS, TRAINING_LOG, TimeBudget
from pwoc3d_keras.training.distribution import Distribution, make_distribution
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.trainer import train

CHILD = os.path.join(os.path.dirname(__file__), "distributed_child.py")
# Of each weight's largest |value|, after three seeded SGD steps at 0.01 from a
# warmed-up start (distributed_child.py). Measured worst on a 2-core AMD EPYC:
# 8.1e-7 (TensorFlow, two logical CPUs), 5.6e-7 to 8.2e-7 (JAX, two host
# devices), 9.0e-7 (PyTorch, two processes); docs/distributed.md.
SAME_WEIGHTS = 1e-3
# Each engine on two devices of this CPU: two logical TensorFlow CPUs, two XLA host devices,
# two PyTorch processes (DistributedDataParallel over gloo, one CPU device each), two
# TensorFlow workers (MultiWorkerMirroredStrategy, one CPU each).
TWO_REPLICAS = pytest.mark.parametrize("distribute, backend, flags", [
    ("mirrored", "tensorflow", None),
    ("data-parallel", "jax", "--xla_force_host_platform_device_count=2"),
    ("data-parallel", "torch", None),
    ("multi-worker", "tensorflow", None),
])


def _environment(**variables):
    env = {key: value for key, value in os.environ.items() if key not in ("TF_CONFIG", "XLA_FLAGS")}
    env.update(variables, TF_CPP_MIN_LOG_LEVEL="2", PYTHONUNBUFFERED="1")
    return env


def test_an_unknown_distribution_is_named():
    with pytest.raises(PWOC3DError, match=r"unknown distribution 'horovod'; choose one of \('none', 'mirrored'"):
        make_distribution("horovod")


def test_a_distribution_of_another_backend_names_the_one_it_needs():
    with pytest.raises(PWOC3DError, match=r"--distribute data-parallel needs the jax or torch backend "
                                          r"\(KERAS_BACKEND=jax\); this process runs tensorflow"):
        make_distribution("data-parallel")


@pytest.mark.extra_large
@pytest.mark.parametrize("distribute, message", [
    ("mirrored", "--distribute mirrored needs the tensorflow backend (KERAS_BACKEND=tensorflow); this process runs torch"),
    ("data-parallel", "--distribute data-parallel under PyTorch runs one process per device: start them with torchrun"),
])
def test_pytorch_refuses_what_would_train_on_one_device(distribute, message):
    code = f"from pwoc3d_keras.training.distribution import make_distribution; make_distribution({distribute!r})"
    result = subprocess.run([sys.executable, "-c", code], env=_environment(KERAS_BACKEND="torch"),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    assert message in result.stderr


def test_multi_worker_without_several_workers_in_tf_config_says_what_to_set(monkeypatch):
    monkeypatch.delenv("TF_CONFIG", raising=False)
    with pytest.raises(PWOC3DError, match=r"--distribute multi-worker trains over several hosts: set TF_CONFIG"):
        make_distribution("multi-worker")


def test_the_global_batch_must_split_over_the_replicas():
    distribution = Distribution("mirrored", 2, contextlib.nullcontext)
    distribution.check_batch_size(4)
    with pytest.raises(PWOC3DError, match="runs 2 replicas; the batch size .* must be a multiple of 2, got 3"):
        distribution.check_batch_size(3)


def test_a_time_budget_stops_every_process_when_any_process_runs_out():
    """Here the clock has time left, but another process's has not: this one stops at the same step."""
    model = keras.Sequential([keras.Input((2,)), keras.layers.Dense(1)])
    model.compile(optimizer="sgd", loss="mse")
    asked = []
    budget = TimeBudget(3600.0, any_process=lambda flag: asked.append(flag) or True)
    x = np.zeros((8, 2), np.float32)
    history = model.fit(x, x[:, :1], batch_size=1, epochs=3, callbacks=[budget], verbose=0)
    assert budget.stopped and asked == [False] and len(history.history["loss"]) == 1


@pytest.mark.extra_large
def test_a_process_that_is_not_the_chief_writes_nothing(tmp_path):
    worker = Distribution("none", 1, contextlib.nullcontext, processes=2, is_chief=False)
    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(2, 1), batch_size=1, steps_per_epoch=1)
    run = tmp_path / "run"
    train(recipe, run, variant="basic", epochs=1, verbose=0, run_eagerly=True, distribute=worker)
    assert not run.exists()


def _run_child(mode, distribute, backend, flags, folder):
    """One child process; two under PyTorch (started by torchrun) and TensorFlow's multi-worker (TF_CONFIG)."""
    env = _environment(KERAS_BACKEND=backend, **({"XLA_FLAGS": flags} if flags else {}))
    argv = [CHILD, mode, distribute, str(folder)]
    if distribute == "multi-worker":
        workers = [f"127.0.0.1:{port}" for port in _free_ports(2)]
        children = [subprocess.Popen([sys.executable] + argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env={**env, "TF_CONFIG": json.dumps(
                                         {"cluster": {"worker": workers}, "task": {"type": "worker", "index": i}})})
                    for i in range(2)]
        try:
            outputs = [child.communicate(timeout=900)[0] for child in children]
        finally:
            for child in children:
                child.kill()
        assert [child.returncode for child in children] == [0, 0], outputs[0][-3000:] + outputs[1][-3000:]
        return
    # torchrun sets WORLD_SIZE, RANK and MASTER_ADDR / MASTER_PORT (a free port
    # with --standalone) in each process; the kill test below uses KERAS_DISTRIBUTION_*.
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2"]
    result = subprocess.run((launcher if backend == "torch" else [sys.executable]) + argv, env=env,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.mark.extra_large
@TWO_REPLICAS
def test_two_replicas_give_the_weights_of_one_device(tmp_path, distribute, backend, flags):
    _run_child("compare", distribute, backend, flags, tmp_path)
    figures = json.loads((tmp_path / "compare.json").read_text())
    assert figures["replicas"] == 2
    trained = [path for path in figures["moved"] if "mean_pixel" not in path]
    assert np.median([figures["moved"][path] for path in trained]) > 1e-3, "the steps moved no weight"
    worst = max(figures["difference"], key=figures["difference"].get)
    assert figures["difference"][worst] < SAME_WEIGHTS, (worst, figures["difference"][worst])


@pytest.mark.extra_large
@TWO_REPLICAS
def test_train_runs_on_two_replicas_and_validates_a_frame_on_each(tmp_path, distribute, backend, flags):
    _run_child("train", distribute, backend, flags, tmp_path)
    with open(tmp_path / "run" / TRAINING_LOG) as f:
        rows = list(csv.DictReader(f))
    assert [int(row["epoch"]) for row in rows] == [0, 1]
    assert all(np.isfinite(float(row["val_loss"])) for row in rows)
    assert (tmp_path / "run" / BEST_WEIGHTS).is_file()


def _free_ports(count):
    sockets = [socket.socket() for _ in range(count)]
    for s in sockets:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in sockets]
    for s in sockets:
        s.close()
    return ports


def _start_workers(run, tmp_path, attempt, backend, epochs=2):
    """Two processes of one data-parallel run (JAX or PyTorch), connected through 127.0.0.1."""
    addresses = ",".join(f"127.0.0.1:{port}" for port in _free_ports(2))
    workers = []
    for index in range(2):
        log = tmp_path / f"writes-{attempt}-{index}.txt"
        out = open(tmp_path / f"output-{attempt}-{index}.txt", "w")
        # A budget that never runs out, so that every step asks all processes (a collective).
        argv = [sys.executable, CHILD, "cli", str(run), str(log), "train", "--output", str(run), "--epochs",
                str(epochs), "--steps-per-epoch", "2", "--batch-size", "2", "--variant", "basic", "--no-staged",
                "--time-budget", "60", "--distribute", "data-parallel"]
        env = _environment(KERAS_BACKEND=backend, KERAS_DISTRIBUTION_JOB_ADDRESSES=addresses,
                           KERAS_DISTRIBUTION_NUM_PROCESSES="2", KERAS_DISTRIBUTION_PROCESS_ID=str(index))
        workers.append((subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT), out, log))
    return workers


def _end(workers):
    for process, out, _ in workers:
        if process.poll() is None:
            process.kill()
        process.wait()
        out.close()


def _committed_epochs(run):
    folder = run / BACKUP_FOLDER
    if not folder.is_dir():
        return []
    return [g.epoch for g in backup.committed_generations(folder) if not isinstance(g, Exception)]


@pytest.mark.extra_large
@pytest.mark.parametrize("backend", ["jax", "torch"])
def test_a_killed_two_process_run_resumes_from_the_chiefs_backup(tmp_path, backend):
    """Two processes on 127.0.0.1: process 1 is killed after epoch 1 is backed up; a rerun ends the run."""
    run = tmp_path / "run"
    workers = _start_workers(run, tmp_path, attempt=1, backend=backend)
    try:
        deadline = time.monotonic() + 600
        while not _committed_epochs(run):
            assert time.monotonic() < deadline, (tmp_path / "output-1-0.txt").read_text()[-3000:]
            assert all(p.poll() is None for p, _, _ in workers), (tmp_path / "output-1-0.txt").read_text()[-3000:]
            time.sleep(0.5)
        workers[1][0].send_signal(signal.SIGKILL)
        # The chief waits in its next collective for the dead process: the test ends it.
        time.sleep(2)
    finally:
        _end(workers)
    assert max(_committed_epochs(run)) < 2

    workers = _start_workers(run, tmp_path, attempt=2, backend=backend)
    try:
        for process, _, _ in workers:
            process.wait(timeout=900)
    finally:
        _end(workers)
    outputs = [(tmp_path / f"output-2-{index}.txt").read_text() for index in range(2)]
    assert [p.returncode for p, _, _ in workers] == [0, 0], outputs[0][-3000:] + outputs[1][-3000:]

    with open(run / TRAINING_LOG) as f:
        assert [int(row["epoch"]) for row in csv.DictReader(f)] == [0, 1]
    assert max(_committed_epochs(run)) == 2
    assert (run / BEST_WEIGHTS).is_file() and (run / BEST_RECORD).is_file() and (run / "results.txt").is_file()
    assert "Epoch 1/2" not in outputs[0], "the rerun started over instead of resuming"
    # Only the chief reports progress, scores the model and prints the report.
    assert "results table:" in outputs[0] and "results table:" not in outputs[1]
    assert "Epoch 2/2" in outputs[0] and "Epoch" not in outputs[1]
    chief_writes = (tmp_path / "writes-2-0.txt").read_text().splitlines()
    # The chief's list is not empty: it committed epoch 2's backup (the audit hook sees writes).
    assert any("epoch-0002" in line for line in chief_writes), chief_writes[:5]
    for attempt in (1, 2):
        assert (tmp_path / f"writes-{attempt}-1.txt").read_text() == "", "process 1 wrote into the run's folder"
