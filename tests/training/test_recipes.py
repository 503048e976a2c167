"""Training recipes: the authors' recipes as stated in the reference, and their schedules."""

import dataclasses

import keras
import pytest

from pwoc3d_keras.constants import MEAN_PIXELS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.training.recipes import RECIPES, get_recipe


def _rate(schedule, step):
    return float(keras.ops.convert_to_numpy(schedule(step)))


@pytest.mark.parametrize(
    "name, rates",
    [
        # (step, expected rate) with 10 steps per epoch; a rate holds through the
        # boundary step and the next one takes over after it.
        ("flyingthings3d", [(0, 1e-4), (650, 1e-4), (651, 5e-5), (850, 5e-5), (851, 1e-5), (10_000, 1e-5)]),
        ("kitti", [(0, 5e-5), (1000, 5e-5), (1001, 1e-5), (1250, 1e-5)]),
    ],
)
def test_schedules_change_rate_at_the_authors_epochs(name, rates):
    schedule = RECIPES[name].learning_rate_schedule(steps_per_epoch=10)
    for step, rate in rates:
        assert _rate(schedule, step) == pytest.approx(rate, rel=1e-6), step


def test_recipes_match_the_authors():
    things, kitti = RECIPES["flyingthings3d"], RECIPES["kitti"]
    assert (things.batch_size, things.crop_size, things.epochs, things.loss) == (2, (512, 960), 100, "authors")
    assert things.augment and things.vertical_flip and things.temporal_flip
    assert things.mean_pixel == MEAN_PIXELS["flyingthings3d"]
    assert (kitti.batch_size, kitti.crop_size, kitti.epochs, kitti.loss) == (1, None, 125, "fine_tuning")
    assert kitti.augment and not kitti.vertical_flip and not kitti.temporal_flip
    assert kitti.mean_pixel == MEAN_PIXELS["kitti"]
    assert kitti.pretrained == "flyingthings3d"
    assert kitti.validation_regions == ("all", "bg", "fg")


def test_constant_rate_without_boundaries():
    recipe = get_recipe("synthetic", learning_rates=(1e-3,), boundary_epochs=(), schedule="piecewise")
    assert recipe.learning_rate_schedule(steps_per_epoch=5) == 1e-3


def test_overrides_replace_fields_and_keep_the_original():
    recipe = get_recipe("flyingthings3d", loss="paper", epochs=3)
    assert (recipe.loss, recipe.epochs) == ("paper", 3)
    assert (RECIPES["flyingthings3d"].loss, RECIPES["flyingthings3d"].epochs) == ("authors", 100)


@pytest.mark.parametrize(
    "name, overrides, message",
    [
        ("imagenet", {}, "unknown training recipe 'imagenet'"),
        ("kitti", {"optimiser": "sgd"}, "unknown TrainingRecipe fields \\['optimiser'\\]"),
        ("kitti", {"loss": "l1"}, "unknown loss 'l1'"),
        ("kitti", {"learning_rates": (1e-4,)}, "1 learning rates need 0 boundary epochs"),
        ("kitti", {"batch_size": 0}, "batch_size must be >= 1"),
        ("synthetic", {"intra_op_threads": 0}, "intra_op_threads must be >= 1 or None, got 0"),
        ("synthetic", {"occlusion_loss_weight": -1.0}, "occlusion_loss_weight must be >= 0"),
        ("kitti", {"occlusion_loss_weight": 0.1}, "only \\('synthetic',\\) have.*got dataset 'kitti'"),
        ("synthetic", {"occlusion_loss_weight": 0.1, "temporal_flip": True}, "with a temporal flip"),
    ],
)
def test_bad_recipes_are_named(name, overrides, message):
    with pytest.raises(PWOC3DError, match=message):
        get_recipe(name, **overrides)


def test_warmup_cosine_rises_linearly_then_falls_along_a_cosine_to_the_final_rate():
    recipe = get_recipe("synthetic", schedule="warmup_cosine", learning_rates=(1e-3, 1e-5), boundary_epochs=(1,),
                        epochs=5, steps_per_epoch=10, stage_one_epochs=None)
    schedule = recipe.learning_rate_schedule(steps_per_epoch=10)
    assert _rate(schedule, 0) == 0.0
    assert _rate(schedule, 5) == pytest.approx(5e-4, rel=1e-5)
    assert _rate(schedule, 10) == pytest.approx(1e-3, rel=1e-5)
    # Halfway through the 40 decay steps the cosine is at the mean of peak and final.
    assert _rate(schedule, 30) == pytest.approx((1e-3 + 1e-5) / 2, rel=1e-5)
    assert _rate(schedule, 50) == pytest.approx(1e-5, rel=1e-4)


def test_the_authors_recipes_keep_adam_without_clipping_or_decay():
    for name in ("flyingthings3d", "kitti"):
        recipe = RECIPES[name]
        assert (recipe.optimizer, recipe.schedule, recipe.weight_decay, recipe.clipnorm, recipe.loss_weights) == (
            "adam", "piecewise", 0.0, None, None)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"schedule": "step"}, "unknown schedule 'step'"),
        ({"optimizer": "sgd"}, "unknown optimizer 'sgd'"),
        ({"schedule": "warmup_cosine", "learning_rates": (1e-3, 1e-5), "boundary_epochs": (500,)},
         "one warm-up epoch before the last"),
        ({"weight_decay": 1e-4, "optimizer": "adam"}, "weight_decay needs the 'adamw' optimizer"),
        ({"loss_weights": (1, 2)}, "5 weights of a multi-scale loss"),
        ({"clipnorm": 0.0}, "clipnorm must be > 0"),
    ],
)
def test_bad_optimizer_settings_are_named(overrides, message):
    with pytest.raises(PWOC3DError, match=message):
        get_recipe("synthetic", **overrides)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("synthetic", {}),
        ("flyingthings3d", {}),
        ("kitti", {}),
        ("synthetic", {"schedule": "piecewise", "learning_rates": (1e-3,), "boundary_epochs": ()}),
    ],
)
def test_the_rate_by_share_is_the_step_schedule_at_the_share_of_steps(name, overrides):
    # One curve, two clocks: a run that follows its budget reads the rate off
    # `rate_at`, one counted in epochs off the Keras schedule.
    recipe = get_recipe(name, **overrides)
    steps_per_epoch = 10
    total = recipe.epochs * steps_per_epoch
    schedule = recipe.learning_rate_schedule(steps_per_epoch)
    for step in sorted({0, 1, 5, 9, 10, 11, total // 3, total // 2, total - 1, total}
                       | {epoch * steps_per_epoch + d for epoch in recipe.boundary_epochs for d in (0, 1)}):
        expected = _rate(schedule, step) if callable(schedule) else schedule
        assert recipe.rate_at(step / total) == pytest.approx(expected, rel=1e-5, abs=1e-12), step


def test_the_rate_by_share_ends_at_the_final_rate_and_clamps():
    recipe = RECIPES["synthetic"]
    assert recipe.rate_at(0.0) == 0.0
    assert recipe.rate_at(recipe.boundary_epochs[0] / recipe.epochs) == pytest.approx(recipe.learning_rates[0])
    assert recipe.rate_at(1.0) == pytest.approx(recipe.learning_rates[1])
    assert (recipe.rate_at(-1.0), recipe.rate_at(2.0)) == (recipe.rate_at(0.0), recipe.rate_at(1.0))


def test_the_synthetic_recipe_stages_and_leaves_out_the_photometric_augmentation():
    recipe = RECIPES["synthetic"]
    assert recipe.staged and 1 <= recipe.stage_one_epochs < recipe.epochs
    assert not (recipe.augment or recipe.temporal_flip)
    assert (recipe.optimizer, recipe.schedule) == ("adamw", "warmup_cosine")
    assert not (RECIPES["flyingthings3d"].staged or RECIPES["kitti"].staged)


def test_a_longer_budget_lengthens_the_epochs_by_the_recipes_budgets_it_holds():
    recipe = RECIPES["synthetic"]
    own = 60.0 * recipe.time_budget_minutes
    steps = recipe.steps_per_epoch
    # Rounded to whole budgets, at least one: 60 minutes hold 8.5 seven times (7.06).
    assert [recipe.for_budget(seconds).steps_per_epoch for seconds in (60.0, own, 1.4 * own, 1.6 * own, 3600.0)] == [
        steps, steps, steps, 2 * steps, 7 * steps]
    assert recipe.for_budget(3600.0) == dataclasses.replace(recipe, steps_per_epoch=7 * steps)
    # Recipes counted in epochs, or in passes over their split, keep theirs.
    assert RECIPES["kitti"].for_budget(3600.0) == RECIPES["kitti"]
    assert dataclasses.replace(recipe, steps_per_epoch=None).for_budget(3600.0).steps_per_epoch is None
