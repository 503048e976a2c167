"""A run that follows its time budget: the learning rate and the stages as functions of the budget's share spent.

A schedule in steps and a budget in seconds disagree whenever the machine's
speed differs from the one the recipe was sized on: a slow hour cut the
cosine short (the run ended at a high rate) and left the last stage a single
epoch. `BudgetSchedule` measures progress in the budget's own unit instead.

    share = start_share + (1 - start_share) * (t - t_first) / (t_end - t_first)

where t_first is the end of the run's first step (its compile, which takes
from seconds to minutes, is not part of the schedule), t_end the end of the
budget, and `start_share` the share a resumed run had reached. Before every
step the optimizer's rate becomes `rate_at(share)`; the fit stops at the end
of the step at which `share` reaches `stop_share` (the first stage's share of a
staged run, or 1). The clock keeps running across fits, so the stages of a
staged run share one schedule, and the second stage's compile is paid from
its own share.

The share is kept in ticks of 1/1000. Over several processes every tick
passes by a collective vote (`any_process`, as `callbacks.TimeBudget`), so
that all of them set the same rate at the same step and stop at the same step.
"""

import time

import keras

# The epochs a fit is allowed when the budget, not an epoch count, ends it.
UNBOUNDED_EPOCHS = 1_000_000
# What a run that follows its budget logs after every step and epoch.
SHARE_LOG = "budget_share"
TICKS = 1000


class BudgetSchedule(keras.callbacks.Callback):
    """Sets the learning rate from the share of a time budget spent, and ends each stage at its share.

    Args:
        seconds: the budget, counted from the first fit's start.
        rate_at: share -> learning rate (`TrainingRecipe.rate_at`).
        start_share: the share already spent (a resumed run; 0 for a new one).
        any_process: as `callbacks.TimeBudget`.

    Attributes:
        share: the share of the schedule reached, from `start_share` to 1.
        stop_share: the share at which the current fit stops (set per stage).
        stopped: whether the budget, not a stage, ended the last fit.
    """

    def __init__(self, seconds, rate_at, start_share=0.0, any_process=bool):
        super().__init__()
        if seconds <= 0:
            raise ValueError(f"time budget must be > 0 seconds, got {seconds}")
        if not 0.0 <= start_share < 1.0:
            raise ValueError(f"start_share must be in [0, 1), got {start_share}")
        self.seconds = float(seconds)
        self.rate_at = rate_at
        self.start_share = float(start_share)
        self.share = self.start_share
        self.stop_share = 1.0
        self.stopped = False
        self._any_process = any_process
        self._end = None
        self._first = None
        self._ticks = 0

    def on_train_begin(self, logs=None):
        if self._end is None:
            self._end = time.monotonic() + self.seconds

    def on_train_batch_begin(self, batch, logs=None):
        self.model.optimizer.learning_rate = self.rate_at(self.share)

    def on_train_batch_end(self, batch, logs=None):
        now = time.monotonic()
        if self._first is None:
            self._first = now
        horizon = max(self._end - self._first, 1e-9)
        local = (now - self._first) / horizon
        while self._ticks < TICKS and self._any_process(local >= (self._ticks + 1) / TICKS):
            self._ticks += 1
        self.share = self.start_share + (1.0 - self.start_share) * self._ticks / TICKS
        if logs is not None:
            logs[SHARE_LOG] = self.share
        if self.share >= self.stop_share:
            self.stopped = self.share >= 1.0
            self.model.stop_training = True

    def on_epoch_end(self, epoch, logs=None):
        if logs is not None:
            logs[SHARE_LOG] = self.share
