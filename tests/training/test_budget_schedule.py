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


def test_a_staged_run_following_its_budget_switches_at_its_share_and_the_full_model_goes_on_down_its_rate(
        tmp_path, monkeypatch):
    # The fake clock makes every step 5 s of the 25-s budget, whatever this
    # machine's speed: on the wall clock a slow compile left the schedule so
    # few seconds that a step overshot the first stage's share.
    clock = _Clock(step=5.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    steps = _Steps(clock)
    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), steps_per_epoch=2)
    report = train(recipe=recipe, output_dir=str(tmp_path), variant="full", width=SMALL_WIDTH, time_budget=25.0,
                   verbose=0, run_eagerly=FEW_STEPS_EAGERLY, evaluate=False, callbacks=[steps])
    first, second = _log(tmp_path / STAGE_ONE_FOLDER), _log(tmp_path)
    assert report.model.pwoc3d_config.variant == "full"
    # The schedule runs from the end of the first step, so the share after
    # step k is (k - 1) / 5; the first stage (share 0.75) ends after step 5
    # at 0.8, and the full model trains on from there to the end of the budget.
    assert recipe.stage_one_time_share == 0.75
    assert [float(row[SHARE_LOG]) for row in first] == [0.2, 0.6, 0.8]
    assert [float(row[SHARE_LOG]) for row in second] == [1.0]
    expected = [recipe.rate_at(0.0)] + [recipe.rate_at(k / 5) for k in range(5)]
    np.testing.assert_allclose(steps.rates, expected, rtol=1e-6)
    # The epochs go on where the first stage's end.
    assert int(second[0]["epoch"]) == int(first[-1]["epoch"]) + 1


class _CrashAfterFirstEpoch(keras.callbacks.Callback):
    def on_epoch_end(self, epoch, logs=None):
        raise RuntimeError("simulated crash")


def test_a_run_resumed_after_a_crash_goes_on_from_the_share_it_had_backed_up(tmp_path, monkeypatch):
    from pwoc3d_keras.training.distribution import make_distribution
    from pwoc3d_keras.training.trainer import _budget_schedule

    clock = _Clock(step=1.0)
    monkeypatch.setattr(budget_schedule.time, "monotonic", clock)
    recipe = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), steps_per_epoch=2)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(recipe=recipe, output_dir=str(tmp_path), variant="basic", width=SMALL_WIDTH, time_budget=60.0,
              verbose=0, run_eagerly=FEW_STEPS_EAGERLY, evaluate=False,
              callbacks=[_Steps(clock), _CrashAfterFirstEpoch()])
    (row,) = _log(tmp_path)
    backed_up = float(row[SHARE_LOG])
    # One second of the schedule's 60 after the first epoch's two steps, in whole ticks.
    assert backed_up == math.floor(TICKS / 60) / TICKS
    schedule = _budget_schedule(recipe, 60.0, str(tmp_path), make_distribution())
    assert schedule.start_share == backed_up
    assert schedule.seconds == pytest.approx(60.0 * (1.0 - backed_up))
