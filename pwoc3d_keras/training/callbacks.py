"""Callbacks of the fit driver: a wall-clock budget, the run's backup, log and best weights, and the full set.

Layout of a run's output folder:

    backup/               `RunState`: weights, optimizer, log and best after every
                          finished epoch (`backup.py`); a rerun resumes from it
    best.weights.h5       the weights of the epoch with the lowest monitored value
    best.json             that epoch, the monitor and its value
    training_log.csv      one row per epoch (kept across resumed runs)
    logs/                 TensorBoard (where the `tensorboard` package is installed)

The progress bar (`ProgressBar`) shows the loss, EPE SF and SF outlier rate
(as "loss", "epe_sf", "sf_%"); the CSV log and TensorBoard keep every metric.
"""

import csv
import importlib.util
import json
import logging
import math
import os
import tempfile
import time

import keras

from pwoc3d_keras.contract import PRED_SCENE_FLOW
from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_copy, atomic_open
from pwoc3d_keras.io.keras_weights import write_weights
from pwoc3d_keras.models.loading import unreadable_weights
from pwoc3d_keras.training import backup
from pwoc3d_keras.training.budget_schedule import SHARE_LOG

# The name Keras gives the validation SF outlier rate of the scene flow
# output: "val_" + output key + "_" + metric name.
BEST_MONITOR = f"val_{PRED_SCENE_FLOW}_outliers_sf"
BEST_WEIGHTS = "best.weights.h5"
BEST_RECORD = "best.json"
TRAINING_LOG = "training_log.csv"
BACKUP_FOLDER = "backup"
# What the progress bar shows of the ~20 logged values (and their "val_"
# twins), under shorter names: the logged ones make a line of over 200 characters.
PROGRESS_METRICS = {"loss": "loss", f"{PRED_SCENE_FLOW}_epe_sf": "epe_sf", f"{PRED_SCENE_FLOW}_outliers_sf": "sf_%",
                    SHARE_LOG: "budget"}
_logger = logging.getLogger(__name__)


class TimeBudget(keras.callbacks.Callback):
    """Stops training after `seconds` of wall-clock time, at the end of a step.

    The clock starts at the first `fit` it joins and keeps running across
    later ones, so one budget covers both stages of a staged run.

    The interrupted epoch still ends normally (validation, logs, backup), so
    nothing finished is lost; `stopped` tells whether the budget ran out.

    `any_process` (`Distribution.any_process`) makes the decision collective in a
    run of several processes: their clocks differ, and a process that stopped
    alone would leave the others waiting in their next all-reduce.
    """

    def __init__(self, seconds, any_process=bool):
        super().__init__()
        if seconds <= 0:
            raise ValueError(f"time budget must be > 0 seconds, got {seconds}")
        self.seconds = float(seconds)
        self.stopped = False
        self._start = None
        self._any_process = any_process

    def on_train_begin(self, logs=None):
        if self._start is None:
            self._start = time.monotonic()

    def on_train_batch_end(self, batch, logs=None):
        if self._any_process(time.monotonic() - self._start >= self.seconds):
            self.stopped = True
            self.model.stop_training = True


class RunState(keras.callbacks.Callback):
    """Backs the run up after every epoch and resumes it; keeps the log and the best weights in step.

    In place of Keras' `BackupAndRestore`, `CSVLogger` and `ModelCheckpoint`,
    which rewrite their files in place (a kill or a full disk mid-write left
    the run unresumable). At the end of epoch N (counted from 1) one backup
    generation is committed (`backup.py`): the model and optimizer, the
    network's weights if `monitor` reached a new minimum, and the training log
    and best record so far. Only then are `training_log.csv`, `best.json` and
    `best.weights.h5` rewritten from it, each atomically. A kill leaves them
    at most one epoch behind the backup, never ahead of it, and the next run
    rewrites them from the generation it resumes from, so that the three
    always agree when training starts.

    On train begin the newest generation whose checksums hold is loaded and
    training continues at the epoch after it; a damaged generation is
    reported (logged with its path) and the one before is tried. Raises
    FormatError naming the damaged files, and what to delete, when none is
    usable.

    A process that is not the run's chief (`is_chief=False`, a run over
    several processes) resumes from the same backup and writes nothing to the
    run's folder. It still writes each epoch's weights, into a scratch folder
    it then deletes: under JAX's multi-process arrays writing the weights is
    a collective, and a process that skipped it would leave the chief waiting.
    """

    def __init__(self, output_dir, monitor=BEST_MONITOR, is_chief=True):
        super().__init__()
        self.output_dir = os.fspath(output_dir)
        self.backup_dir = os.path.join(self.output_dir, BACKUP_FOLDER)
        self.monitor = monitor
        self.is_chief = is_chief
        self.generation = None
        self._best = None

    def on_train_begin(self, logs=None):
        self.generation = self._restore()
        if self.generation is None:
            return
        self.model._initial_epoch = self.generation.epoch
        if "log" not in self.generation.record:
            self._adopt_keras_backup()
        # Every process keeps the best so far, so that all of them write the
        # best weights at the same epochs.
        self._best = self.generation.record["best"]
        if self.is_chief:
            self._publish(best_changed=True)

    def _restore(self):
        problems = []
        for generation in backup.committed_generations(self.backup_dir):
            if not isinstance(generation, FormatError):
                try:
                    self._load(generation.path("state"))
                    return generation
                except FormatError as error:
                    generation = error
            problems.append(str(generation))
            _logger.warning("backup: %s; trying the generation before it", generation)
        if problems:
            raise FormatError(
                f"no usable backup in {self.backup_dir}: {'; '.join(problems)}. Delete {self.backup_dir} to "
                f"train this run again from its first epoch (its training log and best weights then start over)"
            )
        return None

    def _load(self, path):
        with unreadable_weights(path, "backup of the training state"):
            if self.model.optimizer is not None and not self.model.optimizer.built:
                self.model.optimizer.build(self.model.trainable_variables)
            self.model.load_weights(path)

    def _adopt_keras_backup(self):
        """Take the log and best of a run that Keras' `BackupAndRestore` backed up from its files."""
        log, best = [], None
        csv_path, record_path = os.path.join(self.output_dir, TRAINING_LOG), os.path.join(self.output_dir, BEST_RECORD)
        if os.path.isfile(csv_path):
            with open(csv_path, newline="") as f:
                log = [{key: float(value) for key, value in row.items()} for row in csv.DictReader(f)]
            log = [row for row in log if row["epoch"] < self.generation.epoch]
        if os.path.isfile(record_path) and os.path.isfile(os.path.join(self.output_dir, BEST_WEIGHTS)):
            with open(record_path) as f:
                best = json.load(f)
            best = best if best.get("monitor") == self.monitor else None
        self.generation.record.update(log=log, best=best)

    def on_epoch_end(self, epoch, logs=None):
        logs = logs or {}
        if self.monitor not in logs:
            raise KeyError(f"RunState monitors {self.monitor!r}, which the epoch's logs lack; they hold {sorted(logs)}")
        value = float(logs[self.monitor])
        improved = value < (self._best["value"] if self._best is not None else math.inf)
        if improved:
            self._best = {"epoch": epoch + 1, "monitor": self.monitor, "value": value}
        writers = {"state": lambda path: write_weights(self.model, path)}
        if improved:
            writers["best"] = lambda path: save_network_weights(self.model, path)
        if not self.is_chief:
            with tempfile.TemporaryDirectory(prefix="pwoc3d-worker-") as scratch:
                for role, write in writers.items():
                    write(os.path.join(scratch, f"{role}.weights.h5"))
            return
        kept = {}
        if not improved and self.generation is not None and "best" in self.generation.files:
            name = self.generation.files["best"]
            kept = {"files": {"best": name}, "sha256": {name: self.generation.record["sha256"][name]}}
        log = self.generation.record["log"] if self.generation is not None else []
        row = {"epoch": epoch, **{key: float(value) for key, value in logs.items()}}
        self.generation = backup.commit_generation(
            self.backup_dir, epoch + 1, writers, {**kept, "log": log + [row], "best": self._best}
        )
        self._publish(best_changed=improved)

    def _publish(self, best_changed):
        """Rewrite the training log, and the best weights if `best_changed`, from the current generation."""
        record = self.generation.record
        write_training_log(os.path.join(self.output_dir, TRAINING_LOG), record["log"])
        best_file = self.generation.path("best")
        if best_changed and best_file is not None:
            atomic_copy(best_file, os.path.join(self.output_dir, BEST_WEIGHTS))
            with atomic_open(os.path.join(self.output_dir, BEST_RECORD), "w") as f:
                json.dump(record["best"], f, indent=2)


def write_training_log(path, rows):
    """Write the epochs' logs `rows` (dicts with "epoch", from 0) as CSV, as Keras' `CSVLogger` lays it out."""
    keys = sorted({key for row in rows for key in row} - {"epoch"})
    with atomic_open(path, "w") as f:
        writer = csv.DictWriter(f, fieldnames=["epoch", *keys], lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, "epoch": int(row["epoch"])})


def save_network_weights(model, path):
    """Write `model`'s own weights (not its optimizer's) to the `.weights.h5` file `path`."""
    write_weights(keras.Model(model.inputs, model.outputs, name=model.name), path)


def tensorboard_available():
    """Whether the `tensorboard` package, which Keras' TensorBoard callback needs, is installed."""
    return importlib.util.find_spec("tensorboard") is not None


class ProgressBar(keras.callbacks.ProgbarLogger):
    """Keras' progress bar showing `PROGRESS_METRICS` only, by their short names.

    `count_epochs=False` heads each epoch "Epoch N" without a total, for a
    run that its time budget ends (the bar shows the share spent as "budget").
    """

    def __init__(self, count_epochs=True):
        super().__init__()
        self.count_epochs = count_epochs

    def on_epoch_begin(self, epoch, logs=None):
        if self.count_epochs:
            super().on_epoch_begin(epoch, logs)
            return
        self._reset_progbar()
        self._maybe_init_progbar()
        if self.verbose:
            print(f"Epoch {epoch + 1}", flush=True)

    @staticmethod
    def _shown(logs):
        shown = {}
        for key, value in (logs or {}).items():
            prefix = "val_" if key.startswith("val_") else ""
            name = PROGRESS_METRICS.get(key.removeprefix(prefix))
            if name is not None:
                shown[prefix + name] = value
        return shown

    def on_train_batch_end(self, batch, logs=None):
        super().on_train_batch_end(batch, self._shown(logs))

    def on_test_batch_end(self, batch, logs=None):
        super().on_test_batch_end(batch, self._shown(logs))

    def on_epoch_end(self, epoch, logs=None):
        super().on_epoch_end(epoch, self._shown(logs))


def training_callbacks(output_dir, time_budget=None, monitor=BEST_MONITOR, is_chief=True):
    """The callbacks of a run writing to `output_dir` (layout in the module docstring).

    Args:
        output_dir: the run's folder.
        time_budget: seconds after which training stops, or None.
        monitor: the logged value whose minimum selects the best weights.
        is_chief: False in the other processes of a run over several
            processes: they resume from the folder but write nothing to it.

    Returns:
        A list of callbacks; a `TimeBudget`, when given, comes last.
    """
    # The backup is kept after the run ends, so that rerunning into the same
    # folder continues a stopped or finished run.
    callbacks = [RunState(output_dir, monitor, is_chief)]
    # Keras' TensorBoard callback writes through the `tensorboard` package,
    # which tensorflow-cpu does not pull in; without it the CSV log remains.
    if is_chief and tensorboard_available():
        callbacks.append(keras.callbacks.TensorBoard(os.path.join(output_dir, "logs")))
    if time_budget is not None:
        callbacks.append(TimeBudget(time_budget))
    return callbacks
