"""RunState: killed or starved of disk at any moment, a run resumes with no epoch lost or repeated.

The runs are a small dense network under `RunState` in child processes,
killed with a real SIGKILL at chosen writes (a write's last step, the
rename, is where the child kills itself) or stopped by a real full disk.
"""

import csv
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap

import keras
import numpy as np
import pytest

from pwoc3d_keras.contract import PRED_SCENE_FLOW
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import TEMPORARY_PREFIX
from pwoc3d_keras.training import backup
from pwoc3d_keras.training.callbacks import BEST_RECORD, BEST_WEIGHTS, TRAINING_LOG, ProgressBar, RunState


MONITOR = "val_loss"
# Run by each child: fit EPOCHS epochs of a dense network of UNITS units into
# OUTPUT; KILL_AT "NAME:N" sends SIGKILL just before the N-th rename onto NAME.
_CHILD = textwrap.dedent("""
    import os, signal, sys
    import keras, numpy as np
    from pwoc3d_keras.errors import StorageError
    from pwoc3d_keras.training.callbacks import RunState

    output, epochs, units, kill_at = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    if kill_at:
        name, count = kill_at.split(":")
        seen, rename = [0], os.replace

        def replace(source, destination):
            if os.path.basename(destination) == name:
                seen[0] += 1
                if seen[0] == int(count):
                    os.kill(os.getpid(), signal.SIGKILL)
            rename(source, destination)

        os.replace = replace

    class Epochs(keras.callbacks.Callback):
        def on_epoch_begin(self, epoch, logs=None):
            print("epoch", epoch, flush=True)

    keras.utils.set_random_seed(0)
    model = keras.Sequential([keras.Input((8,)), keras.layers.Dense(units), keras.layers.Dense(1)])
    model.compile(keras.optimizers.Adam(1e-3), "mse")
    x = np.random.default_rng(0).normal(size=(16, 8)).astype("float32")
    y = x.sum(axis=1, keepdims=True)
    try:
        model.fit(x, y, validation_data=(x, y), epochs=epochs, batch_size=16, verbose=0,
                  callbacks=[RunState(output, monitor="val_loss"), Epochs()])
    except StorageError as error:
        print(error, file=sys.stderr)
        sys.exit(1)
""")


def _run(output, epochs, units=16, kill_at="", preexec_fn=None):
    """(exit status, the epochs it started, stderr) of one child run."""
    result = subprocess.run([sys.executable, "-c", _CHILD, str(output), str(epochs), str(units), kill_at],
                            capture_output=True, text=True, preexec_fn=preexec_fn, timeout=300)
    started = [int(line.split()[1]) for line in result.stdout.splitlines() if line.startswith("epoch ")]
    return result.returncode, started, result.stderr


def _log(output):
    if not (output / TRAINING_LOG).exists():
        return []
    with open(output / TRAINING_LOG) as f:
        return [{key: float(value) for key, value in row.items()} for row in csv.DictReader(f)]


def _sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _temporaries(output):
    return [os.path.join(root, name) for root, folders, files in os.walk(output)
            for name in folders + files if name.startswith(TEMPORARY_PREFIX)]


def _newest(output):
    return next(backup.committed_generations(output / "backup"))


def _assert_agree(output, epochs):
    """The log holds epochs 0 .. `epochs` - 1 once each, as the newest backup does; the best is its minimum."""
    log = _log(output)
    assert [int(row["epoch"]) for row in log] == list(range(epochs))
    generation = _newest(output)
    assert generation.epoch == epochs
    assert generation.record["log"] == log
    best = int(np.argmin([row[MONITOR] for row in log]))
    record = json.loads((output / BEST_RECORD).read_text())
    assert record == {"epoch": best + 1, "monitor": MONITOR, "value": log[best][MONITOR]}
    assert _sha256(output / BEST_WEIGHTS) == generation.record["sha256"][generation.files["best"]]


@pytest.mark.large
def test_kills_at_the_backup_and_at_the_log_lose_and_repeat_no_epoch(tmp_path):
    output = tmp_path / "run"
    # Killed once epoch 2's state is written, before it is renamed into the backup.
    status, started, _ = _run(output, 3, kill_at="epoch-0002.state.weights.h5:1")
    assert (status, started) == (-signal.SIGKILL, [0, 1])
    assert _newest(output).epoch == 1
    assert len(_temporaries(output)) == 1
    # Resumed at epoch 1; killed after committing it, before the log (its second write) says so.
    status, started, _ = _run(output, 3, kill_at=f"{TRAINING_LOG}:2")
    assert (status, started) == (-signal.SIGKILL, [1])
    assert _newest(output).epoch == 2
    assert [int(row["epoch"]) for row in _log(output)] == [0]
    # Resumed at epoch 2, with epoch 1 back in the log from the backup.
    status, started, stderr = _run(output, 3)
    assert (status, started) == (0, [2]), stderr
    _assert_agree(output, 3)
    assert _temporaries(output) == []
    kept = sorted(name for name in os.listdir(output / "backup") if name.endswith(".json"))
    assert kept == ["epoch-0002.json", "epoch-0003.json"]


@pytest.mark.large
def test_a_full_disk_stops_the_run_with_every_finished_epoch_kept(tmp_path, full_disk):
    folder, preexec_fn = full_disk
    output = folder / "run"
    # On the tmpfs the third generation does not fit; under the file-size
    # limit the state file alone is too large and the first backup fails.
    units = 3000 if preexec_fn is None else 30000
    status, started, stderr = _run(output, 4, units=units, preexec_fn=preexec_fn)
    assert status == 1, stderr[-3000:]
    assert "cannot write" in stderr and str(output) in stderr
    assert _temporaries(output) == []
    committed = [g.epoch for g in backup.committed_generations(output / "backup")]
    assert committed == sorted(committed, reverse=True) and all(isinstance(e, int) for e in committed)
    done = committed[0] if committed else 0
    assert done == (2 if preexec_fn is None else 0)
    assert [int(row["epoch"]) for row in _log(output)] in (list(range(done)), list(range(done - 1)))
    # With room again, the run goes on from the last committed epoch.
    moved = tmp_path / "moved"
    shutil.copytree(output, moved)
    status, started, stderr = _run(moved, 4, units=units)
    assert (status, started) == (0, list(range(done, 4))), stderr
    _assert_agree(moved, 4)


def _fit(output, epochs, callbacks=()):
    """Fit a small dense network in this process; returns the epochs it started."""
    keras.utils.set_random_seed(0)
    model = keras.Sequential([keras.Input((8,)), keras.layers.Dense(16), keras.layers.Dense(1)])
    model.compile(keras.optimizers.Adam(1e-3), "mse")
    x = np.random.default_rng(0).normal(size=(16, 8)).astype("float32")
    history = model.fit(x, x.sum(axis=1, keepdims=True), validation_data=(x, x.sum(axis=1, keepdims=True)),
                        epochs=epochs, batch_size=16, verbose=0, callbacks=list(callbacks))
    return history.epoch


@pytest.mark.multibackend
@pytest.mark.parametrize("damage", ["truncate", "flip_a_data_byte"])
def test_a_damaged_backup_is_named_and_the_one_before_resumes(tmp_path, caplog, damage):
    output = tmp_path / "run"
    _fit(output, 3, [RunState(output, MONITOR)])
    state = output / "backup" / backup.file_name(3, "state")
    data = bytearray(state.read_bytes())
    if damage == "truncate":
        data = data[:96]
    else:
        # Deep in the arrays, where HDF5 would read a wrong weight without noticing.
        data[len(data) - 100] ^= 0xFF
    state.write_bytes(bytes(data))
    assert _fit(output, 4, [RunState(output, MONITOR)]) == [2, 3]
    assert str(state) in caplog.text and "damaged" in caplog.text
    _assert_agree(output, 4)


@pytest.mark.multibackend
def test_no_usable_backup_says_what_to_delete(tmp_path):
    output = tmp_path / "run"
    _fit(output, 2, [RunState(output, MONITOR)])
    for epoch in (1, 2):
        (output / "backup" / backup.file_name(epoch, "state")).write_bytes(b"")
    with pytest.raises(FormatError, match=f"no usable backup in {output / 'backup'}.*Delete {output / 'backup'} to"):
        _fit(output, 3, [RunState(output, MONITOR)])


@pytest.mark.multibackend
def test_a_run_that_keras_backed_up_resumes_and_a_truncated_one_is_named(tmp_path):
    """Runs of earlier versions hold Keras' `BackupAndRestore` files; truncating them was issue 11's repro."""
    output = tmp_path / "run"
    output.mkdir()
    keras_backup = keras.callbacks.BackupAndRestore(str(output / "backup"), delete_checkpoint=False)
    _fit(output, 2, [keras_backup, keras.callbacks.CSVLogger(str(output / TRAINING_LOG))])
    shutil.copytree(output, tmp_path / "truncated")
    assert _fit(output, 3, [RunState(output, MONITOR)]) == [2]
    assert [int(row["epoch"]) for row in _log(output)] == [0, 1, 2]
    assert sorted(os.listdir(output / "backup")) == [
        "epoch-0003.best.weights.h5", "epoch-0003.json", "epoch-0003.state.weights.h5"]

    truncated = tmp_path / "truncated" / "backup" / backup.KERAS_WEIGHTS
    os.truncate(truncated, 1000)
    with pytest.raises(FormatError, match=f"{truncated} is not a readable backup.*Delete {truncated.parent} to"):
        _fit(tmp_path / "truncated", 3, [RunState(tmp_path / "truncated", MONITOR)])


@pytest.mark.multibackend
def test_the_progress_bar_shows_loss_epe_sf_and_sf_outliers_in_a_short_line(capsys):
    names = ["loss"] + [f"{PRED_SCENE_FLOW}_{metric}" for metric in (
        "epe_d1", "epe_d2", "epe_fl", "epe_sf", "outliers_d1", "outliers_d2", "outliers_fl", "outliers_sf",
        "outliers_d1_fg", "outliers_sf_fg")] + [f"level_{level}_loss" for level in (2, 3, 4, 5, 6)]
    logs = {name: 12.3456 for name in names}
    bar = ProgressBar()
    bar.set_params({"verbose": 1, "epochs": 2, "steps": 2})
    bar.on_train_begin()
    bar.on_epoch_begin(0)
    for step in range(2):
        bar.on_train_batch_end(step, logs)
    bar.on_epoch_end(0, {**logs, **{f"val_{name}": 1.0 for name in names}})
    out = capsys.readouterr().out
    shown = set(re.findall(r" - ([\w%]+): \d", out))
    assert shown == {"loss", "epe_sf", "sf_%", "val_loss", "val_epe_sf", "val_sf_%"}
    assert max(len(line) for line in re.split(r"[\r\n\b]+", out)) < 200


@pytest.mark.multibackend
def test_a_run_that_its_budget_ends_shows_epochs_without_a_total_and_the_share_spent(capsys):
    bar = ProgressBar(count_epochs=False)
    bar.set_params({"verbose": 1, "epochs": 1_000_000, "steps": 2})
    bar.on_train_begin()
    bar.on_epoch_begin(4)
    for step in range(2):
        bar.on_train_batch_end(step, {"loss": 1.0, "budget_share": 0.25})
    bar.on_epoch_end(4, {"loss": 1.0, "budget_share": 0.25})
    out = capsys.readouterr().out
    assert "Epoch 5\n" in out and "1000000" not in out
    assert re.search(r" - budget: 0\.25", out)
