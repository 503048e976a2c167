"""Callbacks of the fit driver: a wall-clock budget, the best weights, and the full set.

Layout of a run's output folder:

    backup/               `keras.callbacks.BackupAndRestore`: weights, optimizer and
                          epoch after every finished epoch; a rerun resumes from it
    best.weights.h5       the weights of the epoch with the lowest monitored value
    best.json             that epoch, the monitor and its value
    training_log.csv      one row per epoch (appended across resumed runs)
    logs/                 TensorBoard (where the `tensorboard` package is installed)
"""

import importlib.util
import json
import math
import os
import time

import keras

from pwoc3d_keras.io.atomic import atomic_open, atomic_path

# The name Keras gives the validation SF outlier rate of the "scene_flow"
# output: "val_" + output key + "_" + metric name.
BEST_MONITOR = "val_scene_flow_outliers_sf"
BEST_WEIGHTS = "best.weights.h5"
BEST_RECORD = "best.json"
TRAINING_LOG = "training_log.csv"


class TimeBudget(keras.callbacks.Callback):
    """Stops training after `seconds` of wall-clock time, at the end of a step.

    The clock starts at the first `fit` it joins and keeps running across
    later ones, so one budget covers both stages of a staged run.

    The interrupted epoch still ends normally (validation, logs, backup), so
    nothing finished is lost; `stopped` tells whether the budget ran out.
    """

    def __init__(self, seconds):
        super().__init__()
        if seconds <= 0:
            raise ValueError(f"time budget must be > 0 seconds, got {seconds}")
        self.seconds = float(seconds)
        self.stopped = False
        self._start = None

    def on_train_begin(self, logs=None):
        if self._start is None:
            self._start = time.monotonic()

    def on_train_batch_end(self, batch, logs=None):
        if time.monotonic() - self._start >= self.seconds:
            self.stopped = True
            self.model.stop_training = True


class BestWeights(keras.callbacks.Callback):
    """Saves the network's weights whenever `monitor` reaches a new minimum.

    Unlike `keras.callbacks.ModelCheckpoint`, the file is written atomically
    and the best value so far is kept in `record_path` beside it, so that a run
    resumed by `BackupAndRestore` does not overwrite a better earlier epoch.
    The file holds the network's weights only (no optimizer state), as
    `pwoc3d_keras.models.load_pwoc3d` reads them.
    """

    def __init__(self, filepath, record_path, monitor=BEST_MONITOR):
        super().__init__()
        self.filepath = os.fspath(filepath)
        self.record_path = os.fspath(record_path)
        self.monitor = monitor
        self.best = math.inf

    def on_train_begin(self, logs=None):
        if os.path.exists(self.record_path) and os.path.exists(self.filepath):
            with open(self.record_path) as f:
                record = json.load(f)
            if record.get("monitor") == self.monitor:
                self.best = float(record["value"])

    def on_epoch_end(self, epoch, logs=None):
        logs = logs or {}
        if self.monitor not in logs:
            raise KeyError(f"BestWeights monitors {self.monitor!r}, which the epoch's logs lack; they hold {sorted(logs)}")
        value = float(logs[self.monitor])
        if not value < self.best:
            return
        self.best = value
        with atomic_path(self.filepath) as tmp:
            save_network_weights(self.model, tmp)
        with atomic_open(self.record_path, "w") as f:
            json.dump({"epoch": epoch + 1, "monitor": self.monitor, "value": value}, f, indent=2)


def save_network_weights(model, path):
    """Write `model`'s own weights (not its optimizer's) to the `.weights.h5` file `path`."""
    weights = keras.Model(model.inputs, model.outputs, name=model.name)
    weights.save_weights(path)


def tensorboard_available():
    """Whether the `tensorboard` package, which Keras' TensorBoard callback needs, is installed."""
    return importlib.util.find_spec("tensorboard") is not None


def training_callbacks(output_dir, time_budget=None, monitor=BEST_MONITOR):
    """The callbacks of a run writing to `output_dir` (layout in the module docstring).

    Args:
        output_dir: the run's folder.
        time_budget: seconds after which training stops, or None.
        monitor: the logged value whose minimum selects the best weights.

    Returns:
        A list of callbacks; a `TimeBudget`, when given, comes last.
    """
    callbacks = [
        # Kept after the run ends (delete_checkpoint=False) so that rerunning
        # into the same folder continues a stopped or finished run.
        keras.callbacks.BackupAndRestore(os.path.join(output_dir, "backup"), delete_checkpoint=False),
        BestWeights(os.path.join(output_dir, BEST_WEIGHTS), os.path.join(output_dir, BEST_RECORD), monitor),
        keras.callbacks.CSVLogger(os.path.join(output_dir, TRAINING_LOG), append=True),
    ]
    # Keras' TensorBoard callback writes through the `tensorboard` package,
    # which tensorflow-cpu does not pull in; without it the CSV log remains.
    if tensorboard_available():
        callbacks.append(keras.callbacks.TensorBoard(os.path.join(output_dir, "logs")))
    if time_budget is not None:
        callbacks.append(TimeBudget(time_budget))
    return callbacks
