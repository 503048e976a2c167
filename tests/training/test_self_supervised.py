"""The self-supervised loss and model: the true motion explains the images best, and no ground truth is read."""

import dataclasses

import keras
import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.constants import PYRAMID_LEVELS
from pwoc3d_keras.contract import GT_SCENE_FLOW, IMAGE_KEYS, MULTISCALE_KEYS, OCCLUSION_VIEWS, PRED_OCCLUSION
from pwoc3d_keras.data.synthetic import SyntheticScenes
from pwoc3d_keras.models import PWOC3D
from pwoc3d_keras.training import trainer
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.self_supervised import SelfSupervisedLoss, SelfSupervisedPWOC3D, photometric_scores
from pwoc3d_keras.training.trainer import compile_for_recipe, train
from small_networks import FEW_STEPS_EAGERLY, SMALL_WIDTH, small_config


def _images(sample):
    return {key: sample[key][None] for key in IMAGE_KEYS}


def _pyramid_outputs(scene_flow):
    """Model-like outputs from a (1, H, W, 4) scene flow in pixels: each level its block average / 20."""
    outputs = {}
    for key, level in zip(MULTISCALE_KEYS, PYRAMID_LEVELS):
        factor = 2**level
        outputs[key] = ops.average_pool(ops.convert_to_tensor(scene_flow / 20.0), factor, strides=factor)
    return outputs


# TensorFlow only: its terms are multibackend in test_photometric.py and test_visibility.py,
# and under JAX, which compiles each eager operation, this costs 20 s.
def test_the_true_motion_explains_the_images_better_than_none_or_half_of_it():
    scenes = SyntheticScenes(2, 128, 256, seed=7)
    loss = SelfSupervisedLoss()
    for index in range(len(scenes)):
        sample = scenes[index]
        truth = sample[GT_SCENE_FLOW][None]
        scores = {name: photometric_scores(_images(sample), truth * factor)
                  for name, factor in (("truth", 1.0), ("half", 0.5), ("zero", 0.0))}
        for view in OCCLUSION_VIEWS:
            error = {name: s[f"census_{view}"] for name, s in scores.items()}
            assert error["truth"] < 0.5 * error["half"] and error["half"] < error["zero"], (view, error)
        totals = {name: float(ops.convert_to_numpy(loss(_images(sample), _pyramid_outputs(truth * factor))))
                  for name, factor in (("truth", 1.0), ("zero", 0.0))}
        assert totals["truth"] < 0.7 * totals["zero"], totals


def test_the_search_term_counts_only_the_sure_matches():
    scene = SyntheticScenes(1, 64, 128, seed=3)[0]
    estimate = ops.convert_to_tensor(_pyramid_outputs(scene[GT_SCENE_FLOW][None])[MULTISCALE_KEYS[-1]])
    loss = SelfSupervisedLoss()
    target = np.array(ops.convert_to_numpy(estimate))
    confidence = np.ones_like(target)
    base = float(ops.convert_to_numpy(loss.level_loss(_images(scene), estimate, 2, target=target)[0]))
    # A target 1 px (at level 2) off in the left half: counted where sure, ignored where not.
    target[:, :, :16] += 2.0**2 / 20.0
    off = float(ops.convert_to_numpy(loss.level_loss(_images(scene), estimate, 2, target=target,
                                                     confidence=confidence)[0]))
    confidence[:, :, :16] = 0.0
    unsure = float(ops.convert_to_numpy(loss.level_loss(_images(scene), estimate, 2, target=target,
                                                        confidence=confidence)[0]))
    # The mean deviation over all pixels and channels: half of them 1 px off.
    np.testing.assert_allclose(off - base, 0.5, rtol=1e-4)
    np.testing.assert_allclose(unsure, base, rtol=1e-5)


def test_network_visibility_reads_the_masks_and_needs_them():
    scene = SyntheticScenes(1, 64, 128, seed=3)[0]
    outputs = _pyramid_outputs(scene[GT_SCENE_FLOW][None] * 0.5)
    network = SelfSupervisedLoss(visibility="network")
    with pytest.raises(ValueError, match="needs the occlusion masks"):
        network(_images(scene), outputs)
    seen = float(ops.convert_to_numpy(network(_images(scene), {**outputs, PRED_OCCLUSION: np.ones((1, 16, 32, 3))})))
    half_hidden = np.ones((1, 16, 32, 3), dtype=np.float32)
    half_hidden[:, :, :16] = 0.0
    hidden = float(ops.convert_to_numpy(network(_images(scene), {**outputs, PRED_OCCLUSION: half_hidden})))
    assert np.isfinite(seen) and np.isfinite(hidden) and seen != hidden
    with pytest.raises(ValueError, match="visibility must be one of"):
        SelfSupervisedLoss(visibility="oracle")


def test_the_model_round_trips_its_config_and_its_weights_are_a_pwoc3d_s():
    loss = SelfSupervisedLoss(level_weights=(0.0, 1.0, 1.0, 1.0, 2.0), smoothness_weight=0.3, visibility="network",
                              search_weight=0.5, search_level=3)
    model = SelfSupervisedPWOC3D(small_config("full"), loss=loss)
    copy = SelfSupervisedPWOC3D.from_config(model.get_config())
    assert copy.self_supervised_loss.get_config() == loss.get_config()
    assert keras.saving.get_registered_object("pwoc3d>SelfSupervisedPWOC3D") is SelfSupervisedPWOC3D
    plain = PWOC3D(small_config("full"))
    plain.set_weights(model.get_weights())
    images = _images(SyntheticScenes(1, 64, 64, seed=1)[0])
    np.testing.assert_array_equal(ops.convert_to_numpy(plain(images)["scene_flow"]),
                                  ops.convert_to_numpy(model(images)["scene_flow"]))


class _RecordingSamples:
    """A synthetic source whose ground truth is NaN and whose every read key is recorded."""

    def __init__(self, scenes, read):
        self.scenes, self.read = scenes, read
        self.names, self.sample_keys = scenes.names, scenes.sample_keys

    def __len__(self):
        return len(self.scenes)

    def __getitem__(self, index):
        read = self.read

        class Sample(dict):
            def __getitem__(self, key):
                read.add(key)
                return super().__getitem__(key)

        sample = self.scenes[index]
        return Sample({key: value if key in IMAGE_KEYS else np.full_like(value, np.nan)
                       for key, value in sample.items()})


def test_no_ground_truth_reaches_the_pipeline_or_the_loss(tmp_path, monkeypatch):
    """Every key the run reads is an image, the loss sees `y=None` and images only, and NaN ground truth is harmless."""
    read, calls = set(), []
    scenes = SyntheticScenes(3, 64, 64, seed=11)
    monkeypatch.setattr(trainer, "recipe_sources",
                        lambda recipe, data_root, seed: (_RecordingSamples(scenes, read),
                                                         _RecordingSamples(scenes, read)))
    compute_loss = SelfSupervisedPWOC3D.compute_loss

    def recording_compute_loss(self, x=None, y=None, y_pred=None, sample_weight=None, training=True):
        calls.append((sorted(x), y))
        return compute_loss(self, x, y, y_pred, sample_weight, training)

    monkeypatch.setattr(SelfSupervisedPWOC3D, "compute_loss", recording_compute_loss)
    recipe = get_recipe("self-supervised-synthetic", frame_size=(64, 64), synthetic_size=(3, 1), steps_per_epoch=2,
                        search_level=3)
    report = train(recipe=recipe, output_dir=str(tmp_path), width=SMALL_WIDTH, epochs=2, verbose=0,
                   run_eagerly=FEW_STEPS_EAGERLY, evaluate=False)
    assert read and read <= set(IMAGE_KEYS), read
    assert calls and all(keys == sorted(IMAGE_KEYS) and y is None for keys, y in calls), calls
    assert isinstance(report.model, SelfSupervisedPWOC3D)
    assert report.model.self_supervised_loss.search_level == 3
    history = report.history.history
    assert np.isfinite(history["loss"]).all() and np.isfinite(history["val_loss"]).all()
    assert all(np.isfinite(w).all() for w in report.model.get_weights())


def test_a_run_from_weights_leaves_the_search_term_out(tmp_path):
    weights = str(tmp_path / "start.weights.h5")
    PWOC3D(small_config("full")).save_weights(weights)
    recipe = get_recipe("self-supervised-synthetic", frame_size=(64, 64), synthetic_size=(2, 1), steps_per_epoch=1)
    report = train(recipe=recipe, output_dir=str(tmp_path / "run"), width=SMALL_WIDTH, epochs=1, verbose=0,
                   weights=weights, run_eagerly=FEW_STEPS_EAGERLY, evaluate=False)
    assert report.model.self_supervised_loss.search_weight == 0.0
    assert recipe.search_weight == 1.0


def test_the_self_supervised_loss_needs_its_model_and_takes_no_ground_truth_options():
    recipe = get_recipe("self-supervised-synthetic")
    with pytest.raises(Exception, match="SelfSupervisedPWOC3D"):
        compile_for_recipe(PWOC3D(small_config("fpn")), recipe, steps_per_epoch=1)
    with pytest.raises(Exception, match="takes no occlusion loss"):
        dataclasses.replace(recipe, occlusion_loss_weight=1.0)
    with pytest.raises(Exception, match="unknown visibility"):
        dataclasses.replace(recipe, visibility="oracle")
    with pytest.raises(Exception, match="search_weight must be >= 0"):
        dataclasses.replace(recipe, search_weight=-1.0)
    with pytest.raises(Exception, match="search_level must be a pyramid level in 1..6, got 0"):
        dataclasses.replace(recipe, search_level=0)
    with pytest.raises(ValueError, match="search_level must be in 1..6, got 7"):
        SelfSupervisedLoss(search_level=7)


@pytest.mark.multibackend
@pytest.mark.large
def test_fit_steps_lower_the_self_supervised_loss():
    """Compiled steps on one fixed batch at a high rate lower the loss, on every backend."""
    keras.utils.set_random_seed(0)
    recipe = get_recipe("self-supervised-synthetic", learning_rates=(1e-3,), boundary_epochs=(),
                        schedule="piecewise")
    model = SelfSupervisedPWOC3D(small_config("full"))
    compile_for_recipe(model, recipe, steps_per_epoch=1)
    sample = SyntheticScenes(1, 64, 128, seed=2)[0]
    history = model.fit(_images(sample), epochs=12, verbose=0)
    losses = history.history["loss"]
    assert np.all(np.isfinite(losses))
    assert min(losses[-3:]) < 0.9 * losses[0], losses

