"""recipe_sources and dataset_split: the synthetic recipe's training scenes, and a held-out split that never moves."""

import dataclasses

import pytest

from pwoc3d_keras.contract import BACKWARD_KEYS, SAMPLE_KEYS, TRAINING_KEYS
from pwoc3d_keras.data.synthetic.scene import SceneOptions
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.evaluation.scoring import ZERO_ROW, score
from pwoc3d_keras.training.recipes import RECIPES
from pwoc3d_keras.training.sources import dataset_split, recipe_sources

# The held-out split's published zero-motion figures (docs/training.md, README):
# every table since 0.1 compares against these, so the split must not change.
HELD_OUT_ZERO_MOTION = {"outliers_sf": 37.16, "outliers_d1": 35.04, "outliers_fl": 27.97, "epe_sf": 10.68}


def test_the_synthetic_recipe_trains_on_its_own_scene_options_and_scores_the_defaults():
    recipe = RECIPES["synthetic"]
    train, val = recipe_sources(recipe)
    options = dict(recipe.synthetic_train_scenes)
    assert options, "the synthetic recipe widens its training scenes"
    for name, value in options.items():
        assert getattr(train.options, name) == value
    assert val.options == SceneOptions()


def test_training_scenes_render_what_a_batch_reads_and_the_held_out_ones_everything():
    recipe = RECIPES["synthetic"]
    train, val = recipe_sources(recipe)
    assert train.sample_keys == TRAINING_KEYS and val.sample_keys == SAMPLE_KEYS
    flipped, _ = recipe_sources(dataclasses.replace(recipe, temporal_flip=True))
    assert set(flipped.sample_keys) == set(TRAINING_KEYS + BACKWARD_KEYS)


def test_the_held_out_split_refuses_scene_options():
    with pytest.raises(PWOC3DError, match="held-out synthetic scenes keep the default scene options"):
        dataset_split("synthetic", "val", scene_options={"num_objects": (4, 10)})


def test_the_held_out_split_still_scores_the_published_zero_motion_figures():
    results = score(None, dataset_split("synthetic", "val"), verbose=0)[ZERO_ROW]
    for key, published in HELD_OUT_ZERO_MOTION.items():
        assert round(results[key], 2) == published, key
