"""Training presets: the authors' recipes as stated in the reference, and their schedules."""

import keras
import pytest

from pwoc3d_keras.constants import MEAN_PIXELS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.training.presets import PRESETS, get_preset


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
    schedule = PRESETS[name].learning_rate_schedule(steps_per_epoch=10)
    for step, rate in rates:
        assert _rate(schedule, step) == pytest.approx(rate, rel=1e-6), step


def test_recipes_match_the_authors():
    things, kitti = PRESETS["flyingthings3d"], PRESETS["kitti"]
    assert (things.batch_size, things.crop_size, things.epochs, things.loss) == (2, (512, 960), 100, "authors")
    assert things.augment and things.vertical_flip and things.temporal_flip
    assert things.mean_pixel == MEAN_PIXELS["flyingthings3d"]
    assert (kitti.batch_size, kitti.crop_size, kitti.epochs, kitti.loss) == (1, None, 125, "fine_tuning")
    assert kitti.augment and not kitti.vertical_flip and not kitti.temporal_flip
    assert kitti.mean_pixel == MEAN_PIXELS["kitti"]
    assert kitti.pretrained == "flyingthings3d"
    assert kitti.validation_regions == ("all", "bg", "fg")


def test_constant_rate_without_boundaries():
    preset = get_preset("synthetic", learning_rates=(1e-3,), boundary_epochs=())
    assert preset.learning_rate_schedule(steps_per_epoch=5) == 1e-3


def test_overrides_replace_fields_and_keep_the_original():
    preset = get_preset("flyingthings3d", loss="paper", epochs=3)
    assert (preset.loss, preset.epochs) == ("paper", 3)
    assert (PRESETS["flyingthings3d"].loss, PRESETS["flyingthings3d"].epochs) == ("authors", 100)


@pytest.mark.parametrize(
    "name, overrides, message",
    [
        ("imagenet", {}, "unknown training preset 'imagenet'"),
        ("kitti", {"optimiser": "sgd"}, "unknown TrainingPreset fields \\['optimiser'\\]"),
        ("kitti", {"loss": "l1"}, "unknown loss 'l1'"),
        ("kitti", {"learning_rates": (1e-4,)}, "1 learning rates need 0 boundary epochs"),
        ("kitti", {"batch_size": 0}, "batch_size must be >= 1"),
    ],
)
def test_bad_presets_are_named(name, overrides, message):
    with pytest.raises(PWOC3DError, match=message):
        get_preset(name, **overrides)
