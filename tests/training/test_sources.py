"""recipe_sources and dataset_split: the synthetic recipe's training scenes, a held-out split that never moves,
and folders of stereo sequences for self-supervised training."""

import dataclasses

import cv2
import numpy as np
import pytest

from pwoc3d_keras.contract import BACKWARD_KEYS, IMAGE_KEYS, SAMPLE_KEYS, TRAINING_KEYS
from pwoc3d_keras.data.synthetic.scene import SceneOptions
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.evaluation.scoring import ZERO_ROW, score
from pwoc3d_keras.training.recipes import RECIPES
from pwoc3d_keras.training.sources import ImagesOnly, dataset_split, fit_crop_to_frames, recipe_sources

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


def test_self_supervised_training_scenes_render_the_images_only_and_the_held_out_ones_everything():
    train, val = recipe_sources(RECIPES["self-supervised-synthetic"])
    assert train.sample_keys == IMAGE_KEYS and val.sample_keys == SAMPLE_KEYS
    sample = ImagesOnly(val)[0]
    assert sorted(sample) == sorted(IMAGE_KEYS) and ImagesOnly(val).sample_keys == IMAGE_KEYS


def _sequence(folder, frames, height=64, width=128):
    for frame in range(frames):
        for camera in ("left", "right"):
            path = folder / camera / f"{frame}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            assert cv2.imwrite(str(path), np.zeros((height, width, 3), np.uint8))


def test_a_sequence_folder_holds_out_its_last_tenth_and_the_crop_fits_its_frames(tmp_path):
    _sequence(tmp_path / "a", 15)
    _sequence(tmp_path / "b", 16)
    train = dataset_split("sequences", "train", str(tmp_path))
    val = dataset_split("sequences", "val", str(tmp_path))
    # 29 samples (two consecutive frames each): the last 3 held out.
    assert len(train) == 26 and val.names == ["b/12", "b/13", "b/14"]
    assert train.sample_keys == IMAGE_KEYS and sorted(val[0]) == sorted(IMAGE_KEYS)
    recipe = RECIPES["self-supervised"]
    assert fit_crop_to_frames(recipe, train).crop_size == (64, 128)
    assert fit_crop_to_frames(RECIPES["synthetic"], train) is RECIPES["synthetic"]
    _sequence(tmp_path / "one", 2)
    with pytest.raises(PWOC3DError, match="training needs at least 2"):
        dataset_split("sequences", "train", str(tmp_path / "one"))
    with pytest.raises(PWOC3DError, match="needs its folder"):
        recipe_sources(recipe)
