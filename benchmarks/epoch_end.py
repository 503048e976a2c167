"""What the end of an epoch costs beside its steps: the validation, then the backup and the log.

Trains the synthetic recipe (`trainer.train`, TensorFlow unless KERAS_BACKEND
says otherwise) for a short budget into a temporary folder and times, per
epoch after the first of each stage (which compiles), the validation (`on_test_begin` to
`on_test_end`) and the whole epoch end (the last step's end to the end of the
callbacks' `on_epoch_end`: the validation, the backup of the model and
optimizer, the best weights when they improved, the training log), beside the
median training step. The share is that of an epoch of `--steps-per-epoch`
steps: what `TrainingRecipe.for_budget` saves by lengthening the epochs of a
longer budget.

    python benchmarks/epoch_end.py [--minutes 3] [--steps-per-epoch 100]
"""

import argparse
import tempfile
import time

import numpy as np
import keras

from machine import describe
from pwoc3d_keras.training.trainer import train


class EpochClock(keras.callbacks.Callback):
    """Seconds of every training step, validation and epoch end (run after the trainer's own callbacks)."""

    def __init__(self):
        super().__init__()
        self.steps, self.validations, self.epoch_ends = [], [], []
        self._step_start = self._last_step_end = self._validation_start = None
        self._first_epoch = True

    def on_train_begin(self, logs=None):
        # Each stage's first epoch compiles its evaluation step: left out.
        self._first_epoch = True

    def on_train_batch_begin(self, batch, logs=None):
        self._step_start = time.perf_counter()

    def on_train_batch_end(self, batch, logs=None):
        self._last_step_end = time.perf_counter()
        self.steps.append(self._last_step_end - self._step_start)

    def on_test_begin(self, logs=None):
        self._validation_start = time.perf_counter()

    def on_test_end(self, logs=None):
        if not self._first_epoch:
            self.validations.append(time.perf_counter() - self._validation_start)

    def on_epoch_end(self, epoch, logs=None):
        if not self._first_epoch:
            self.epoch_ends.append(time.perf_counter() - self._last_step_end)
        self._first_epoch = False


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=3.0, help="the training budget (default: 3)")
    parser.add_argument("--steps-per-epoch", type=int, default=100, help="steps per epoch (default: 100)")
    args = parser.parse_args()
    clock = EpochClock()
    with tempfile.TemporaryDirectory(prefix="epoch-end-") as folder:
        train(output_dir=folder, time_budget=60.0 * args.minutes, steps_per_epoch=args.steps_per_epoch,
              callbacks=[clock], verbose=0, evaluate=False)
    # The first steps compile.
    step = float(np.median(clock.steps[5:]))
    validation = float(np.median(clock.validations))
    epoch_end = float(np.median(clock.epoch_ends))
    epoch = args.steps_per_epoch * step
    print(describe())
    print(f"{len(clock.steps)} steps; {len(clock.epoch_ends)} epoch ends of {args.steps_per_epoch}-step epochs timed")
    print(f"median step {step:.3f} s; an epoch's steps {epoch:.1f} s")
    print(f"validation  median {validation:.2f} s ({100 * validation / (epoch + epoch_end):.1f} % of an epoch)")
    print(f"epoch end   median {epoch_end:.2f} s ({100 * epoch_end / (epoch + epoch_end):.1f} % of an epoch), "
          f"of it backup and log {epoch_end - validation:.2f} s")
    print("epoch ends (s): " + " ".join(f"{seconds:.2f}" for seconds in clock.epoch_ends))


if __name__ == "__main__":
    main()
