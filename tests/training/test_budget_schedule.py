"""A run that follows its time budget: the rate by the share spent, stages at their share, resumes from it."""

import csv
import math

import keras
import numpy as np
import pytest

from pwoc3d_keras.training import budget_schedule
from pwoc3d_keras.training.budget_schedule import SHARE_LOG, TICKS, BudgetSchedule
from pwoc3d_keras.training.callbacks import TRAINING_LOG
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.trainer import STAGE_ONE_FOLDER, train
from small_networks import FEW_STEPS_EAGERLY, SMALL_WIDTH


class _Clock:
    """A stand-in for `time.monotonic` that each training step advances by `step` seconds."""

    def __init__(self, step):
        self.now, self.step = 0.0, step

    def __call__(self):
        return self.now


class _Steps(keras.callbacks.Callback):
    """Advances the clock after every step and records the rate each step trained with."""

    def __init__(self, clock):
        super().__init__()
        self.clock, self.rates = clock, []

    def on_train_batch_end(self, batch, logs=None):
        self.rates.append(float(keras.ops.convert_to_numpy(self.model.optimizer.learning_rate)))
        self.clock.now += self.clock.step


def _fit(schedule, clock, *extra):
    model = keras.Sequential([keras.Input((2,)), keras.layers.Dense(1)])
    model.compile(optimizer=keras.optimizers.Adam(0.0), loss="mse")
    steps = _Steps(clock)
    x, y = np.zeros((4, 2), "float32"), np.zeros((4, 1), "float32")
    history = model.fit(x, y, batch_size=1, epochs=budget_schedule.UNBOUNDED_EPOCHS, steps_per_epoch=4, verbose=0,
                        callbacks=[steps, schedule, *extra])
    return history, steps.rates


RECIPE = get_recipe("synthetic")


@pytest.mark.multibackend
def test_the_rate_follows_the_share_of_the_budget_from_the_first_step_on(monkeypatch):
    # A 100-second budget; the first step (the compile) takes 10 of them, the others 1.
    clock = _Clock(step=10.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    schedule = BudgetSchedule(100.0, RECIPE.rate_at)

    class _FastAfterFirst(keras.callbacks.Callback):
        def on_train_batch_end(self, batch, logs=None):
            clock.step = 1.0

    history, rates = _fit(schedule, clock, _FastAfterFirst())
    # The schedule's 90 seconds run from the end of the first step: the first
    # step trains at share 0, the k-th after it at share (k - 1) / 90, whole ticks.
    assert len(rates) == 1 + 90
    expected = [RECIPE.rate_at(0.0)] + [RECIPE.rate_at(math.floor(TICKS * k / 90 + 1e-9) / TICKS) for k in range(90)]
    np.testing.assert_allclose(rates, expected, rtol=1e-6, atol=1e-12)
    assert schedule.share == 1.0 and schedule.stopped
    # Epochs run until the budget ends; the last one is cut short and still logged.
    assert len(history.history["loss"]) == 23
    assert history.history[SHARE_LOG][-1] == 1.0


@pytest.mark.multibackend
def test_a_stage_ends_at_its_share_and_the_next_fit_continues_the_clock(monkeypatch):
    clock = _Clock(step=1.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    schedule = BudgetSchedule(41.0, RECIPE.rate_at)
    schedule.stop_share = 0.75
    _, first = _fit(schedule, clock)
    assert schedule.share == 0.75 and not schedule.stopped
    # 40 seconds of schedule after the first step: 0.75 of it after 30 more steps.
    assert len(first) == 31
    schedule.stop_share = 1.0
    _, second = _fit(schedule, clock)
    assert len(second) == 10 and schedule.stopped
    assert second[0] == pytest.approx(RECIPE.rate_at(0.75))


@pytest.mark.multibackend
def test_a_resumed_schedule_maps_its_own_time_onto_the_rest_of_the_budget(monkeypatch):
    clock = _Clock(step=1.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    schedule = BudgetSchedule(21.0, RECIPE.rate_at, start_share=0.6)
    _, rates = _fit(schedule, clock)
    assert rates[0] == pytest.approx(RECIPE.rate_at(0.6))
    assert rates[11] == pytest.approx(RECIPE.rate_at(0.6 + 0.4 * 0.5))
    assert len(rates) == 21 and schedule.share == 1.0


@pytest.mark.multibackend
def test_over_several_processes_a_tick_passes_once_any_process_is_past_it(monkeypatch):
    clock = _Clock(step=1.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    votes = []

    def another_process_at_the_end(flag):
        votes.append(flag)
        return True

    schedule = BudgetSchedule(11.0, RECIPE.rate_at, any_process=another_process_at_the_end)
    _, rates = _fit(schedule, clock)
    # This process is at share 0 after its first step; the other one's votes
    # carry every tick, so this one stops with it at that step.
    assert len(rates) == 1 and schedule.share == 1.0 and schedule.stopped
    assert len(votes) == TICKS and not any(votes)


def _log(folder):
    with open(folder / TRAINING_LOG) as f:
        return list(csv.DictReader(f))


def test_a_staged_run_following_its_budget_switches_at_its_share_and_ends_at_the_final_rate(tmp_path):
    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), steps_per_epoch=2)
    report = train(recipe=recipe, output_dir=str(tmp_path), variant="full", width=SMALL_WIDTH, time_budget=25.0,
                   verbose=0, run_eagerly=FEW_STEPS_EAGERLY, evaluate=False)
    first, second = _log(tmp_path / STAGE_ONE_FOLDER), _log(tmp_path)
    assert report.model.pwoc3d_config.variant == "full"
    shares = [float(row[SHARE_LOG]) for row in first + second]
    assert shares == sorted(shares)
    # A step is a few per cent of this budget: the first stage ends at the
    # step that reaches its share.
    assert recipe.stage_one_time_share <= float(first[-1][SHARE_LOG]) < 0.9
    assert shares[-1] == 1.0
    # The epochs go on where the first stage's end, and the second stage's
    # rate goes on down the cosine from there (where it ends: the tests with a
    # fake clock above; at this budget the second stage may be a single step).
    assert int(second[0]["epoch"]) == int(first[-1]["epoch"]) + 1
    rate = float(keras.ops.convert_to_numpy(report.model.optimizer.learning_rate))
    assert recipe.learning_rates[1] <= rate <= recipe.rate_at(float(first[-1][SHARE_LOG])) * (1 + 1e-6)


class _CrashAfterFirstEpoch(keras.callbacks.Callback):
    def on_epoch_end(self, epoch, logs=None):
        raise RuntimeError("simulated crash")


def test_a_run_resumed_after_a_crash_goes_on_from_the_share_it_had_backed_up(tmp_path):
    from pwoc3d_keras.training.distribution import make_distribution
    from pwoc3d_keras.training.trainer import _budget_schedule

    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), steps_per_epoch=2)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(recipe=recipe, output_dir=str(tmp_path), variant="basic", width=SMALL_WIDTH, time_budget=60.0,
              verbose=0, run_eagerly=FEW_STEPS_EAGERLY, evaluate=False, callbacks=[_CrashAfterFirstEpoch()])
    (row,) = _log(tmp_path)
    backed_up = float(row[SHARE_LOG])
    assert 0.0 < backed_up < 1.0
    schedule = _budget_schedule(recipe, 60.0, str(tmp_path), make_distribution())
    assert schedule.start_share == backed_up
    assert schedule.seconds == pytest.approx(60.0 * (1.0 - backed_up))
