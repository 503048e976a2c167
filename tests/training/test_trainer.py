"""The fit driver: training lowers the loss, runs resume, weights move between variants."""

import csv
import dataclasses

import keras
import numpy as np
import pytest

from pwoc3d_keras.constants import MEAN_PIXELS
from pwoc3d_keras.contract import MULTISCALE_KEYS
from pwoc3d_keras.errors import CheckpointError, PWOC3DError
from pwoc3d_keras.models import PWOC3D
from pwoc3d_keras.training import callbacks as run_callbacks
from pwoc3d_keras.training.pipeline import make_dataset
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.sources import dataset_split
from pwoc3d_keras.training.staging import copy_shared_weights
from pwoc3d_keras.training.trainer import (
    STAGE_ONE_FOLDER,
    build_loss_and_metrics,
    build_model,
    compile_for_recipe,
    train,
)
from small_networks import FEW_STEPS_EAGERLY, SMALL_WIDTH, small_model


TINY = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), batch_size=1, steps_per_epoch=1)


def _layer_weights(model):
    """{layer name: its weight arrays}; weight paths repeat across the sub-networks, layer names do not."""
    return {layer.name: layer.get_weights() for layer in model.layers if layer.weights}


def _assert_layers_equal(actual, expected, skip=()):
    for name, values in expected.items():
        if name not in skip:
            assert len(actual[name]) == len(values), name
            for a, b in zip(actual[name], values):
                np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.multibackend
@pytest.mark.large
def test_fit_steps_lower_the_loss():
    """Ten compiled steps on one fixed batch at a high rate overfit it."""
    keras.utils.set_random_seed(0)
    recipe = get_recipe("synthetic", learning_rates=(1e-3,), boundary_epochs=(), schedule="piecewise")
    model = small_model("full")
    source = dataset_split("synthetic", "train", synthetic_shape=(1, 64, 64))
    inputs, targets = next(iter(make_dataset(source, output_keys=list(model.output))))
    compile_for_recipe(model, recipe, steps_per_epoch=1)
    inputs = {k: v.numpy() for k, v in inputs.items()}
    targets = {k: v.numpy() for k, v in targets.items()}
    history = model.fit(inputs, targets, epochs=10, verbose=0)
    losses = history.history["loss"]
    assert np.all(np.isfinite(losses))
    assert losses[-1] < 0.8 * losses[0], losses


@pytest.mark.multibackend
def test_the_recipe_chooses_adamw_its_decay_clipping_and_schedule():
    recipe = get_recipe("synthetic", optimizer="adamw", weight_decay=1e-4, clipnorm=1.0, schedule="warmup_cosine",
                        learning_rates=(1e-3, 1e-5), boundary_epochs=(1,), epochs=4, steps_per_epoch=5,
                        stage_one_epochs=None)
    model = small_model("basic")
    compile_for_recipe(model, recipe, steps_per_epoch=5)
    optimizer = model.optimizer
    assert isinstance(optimizer, keras.optimizers.AdamW)
    assert (optimizer.weight_decay, optimizer.global_clipnorm) == (1e-4, 1.0)
    assert float(keras.ops.convert_to_numpy(optimizer.learning_rate)) == 0.0  # warm-up starts at 0
    adam = get_recipe("flyingthings3d")
    compile_for_recipe(model, adam, steps_per_epoch=5)
    optimizer = model.optimizer
    assert isinstance(optimizer, keras.optimizers.Adam) and not isinstance(optimizer, keras.optimizers.AdamW)
    assert optimizer.global_clipnorm is None


def _training_state(model):
    """(weights per layer, the optimizer's variables: iterations and Adam's moments) as NumPy arrays."""
    # Names, not paths: a path starts with the optimizer's name, which differs between instances.
    optimizer = [(v.name, keras.ops.convert_to_numpy(v)) for v in model.optimizer.variables]
    return _layer_weights(model), optimizer


def _assert_states_equal(actual, expected):
    (actual_layers, actual_optimizer), (expected_layers, expected_optimizer) = actual, expected
    assert sorted(actual_layers) == sorted(expected_layers)
    _assert_layers_equal(actual_layers, expected_layers)
    assert [name for name, _ in actual_optimizer] == [name for name, _ in expected_optimizer]
    for (name, a), (_, b) in zip(actual_optimizer, expected_optimizer):
        np.testing.assert_array_equal(a, b, err_msg=name)


class _FailAfterEpoch(keras.callbacks.Callback):
    """Crashes at the end of `epoch`, after the driver's callbacks backed it up; keeps the state backed up."""

    def __init__(self, epoch):
        super().__init__()
        self.epoch = epoch
        self.state = None

    def on_epoch_end(self, epoch, logs=None):
        if epoch == self.epoch:
            self.state = _training_state(self.model)
            raise RuntimeError("simulated crash")


class _StateAtStart(keras.callbacks.Callback):
    """The state a run starts training from: callbacks run after the driver's, so after its restore."""

    def on_train_begin(self, logs=None):
        self.state = _training_state(self.model)


class _EpochRecorder(keras.callbacks.Callback):
    def __init__(self):
        super().__init__()
        self.epochs = []

    def on_epoch_begin(self, epoch, logs=None):
        self.epochs.append(epoch)


only_tensorflow = pytest.mark.skipif(
    keras.backend.backend() != "tensorflow",
    reason="Keras defers building the compiled loss and metrics into the first trace on TensorFlow only",
)


@only_tensorflow
@pytest.mark.large
def test_each_stage_of_a_run_traces_its_training_step_once(tmp_path, monkeypatch):
    """The compiled loss and metrics exist before a stage's first step, so TensorFlow traces its step once, not twice."""
    import tensorflow as tf

    traces = []
    original_call = PWOC3D.__call__

    def counting_call(self, inputs, *args, **kwargs):
        if kwargs.get("training") and not tf.executing_eagerly():
            traces.append(self.name)
        return original_call(self, inputs, *args, **kwargs)

    monkeypatch.setattr(PWOC3D, "__call__", counting_call)
    train(recipe=TINY, output_dir=str(tmp_path), variant="full", staged=True, epochs=2, verbose=0,
          width=SMALL_WIDTH, evaluate=False)
    assert traces == ["pwoc3d_fpn", "pwoc3d_full"]


@only_tensorflow
def test_building_the_loss_and_metrics_first_leaves_the_step_and_the_weights_as_they_were():
    """A built model and an unbuilt copy take the same first step: same loss, same metrics, same new weights.

    The steps run eagerly (the numbers are the point, not the trace).
    """
    recipe = get_recipe("synthetic")
    source = dataset_split("synthetic", "train", synthetic_shape=(1, 64, 64))
    built, unbuilt = small_model("basic"), small_model("basic")
    unbuilt.set_weights(built.get_weights())
    batch = next(iter(make_dataset(source, output_keys=list(built.output))))
    for model in (built, unbuilt):
        compile_for_recipe(model, recipe, steps_per_epoch=1, run_eagerly=True)
    before = built.get_weights()
    build_loss_and_metrics(built, batch)
    for a, b in zip(built.get_weights(), before):
        np.testing.assert_array_equal(a, b)
    logs = [model.train_on_batch(*batch, return_dict=True) for model in (built, unbuilt)]
    assert logs[0].keys() == logs[1].keys()
    for key in logs[0]:
        np.testing.assert_allclose(logs[0][key], logs[1][key], rtol=1e-6, err_msg=key)
    for a, b in zip(built.get_weights(), unbuilt.get_weights()):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)


class _StopAtStart(keras.callbacks.Callback):
    """Keeps the weights a run starts from, then stops it before its first step."""

    def on_train_begin(self, logs=None):
        self.weights = _layer_weights(self.model)
        raise RuntimeError("stopped at the start")


@pytest.mark.multibackend
def test_the_seed_decides_the_initial_weights(tmp_path):
    """Two runs of one seed in one process start from the same weights; another seed from other ones."""
    starts = []
    for run, seed in enumerate((3, 3, 4)):
        start = _StopAtStart()
        with pytest.raises(RuntimeError, match="stopped at the start"):
            train(recipe=TINY, output_dir=str(tmp_path / str(run)), variant="basic", epochs=1, seed=seed,
                  callbacks=[start], verbose=0, run_eagerly=FEW_STEPS_EAGERLY, width=SMALL_WIDTH, evaluate=False)
        starts.append(start.weights)
    _assert_layers_equal(starts[1], starts[0])
    assert any(not np.array_equal(a, b) for name in starts[0] for a, b in zip(starts[0][name], starts[2][name]))


def _log_epochs(output_dir):
    with open(output_dir / run_callbacks.TRAINING_LOG) as f:
        return [int(row["epoch"]) for row in csv.DictReader(f)]


@pytest.mark.multibackend
@pytest.mark.large_under("jax")
def test_interrupted_run_resumes_at_the_next_epoch(tmp_path):
    common = dict(recipe=TINY, output_dir=str(tmp_path), variant="basic", verbose=0, run_eagerly=FEW_STEPS_EAGERLY,
                  width=SMALL_WIDTH, evaluate=False)
    crash = _FailAfterEpoch(1)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(epochs=3, callbacks=[crash], **common)
    assert _log_epochs(tmp_path) == [0, 1]
    first = _layer_weights(build_model("basic", TINY.mean_pixel, tmp_path / run_callbacks.BEST_WEIGHTS,
                                       width=SMALL_WIDTH))
    # Two finished epochs of one step: the state the backup was written from.
    assert dict(crash.state[1])["iteration"] == 2

    recorder, start = _EpochRecorder(), _StateAtStart()
    report = train(epochs=3, callbacks=[recorder, start], **common)
    model, history = report.model, report.history
    # The rerun builds a fresh model and optimizer: this state can only have come from the backup.
    _assert_states_equal(start.state, crash.state)
    assert recorder.epochs == [2]
    assert _log_epochs(tmp_path) == [0, 1, 2]
    assert run_callbacks.BEST_MONITOR in history.history
    assert (tmp_path / run_callbacks.BEST_WEIGHTS).is_file()
    # The resumed run trained on from where the first stopped.
    resumed = _layer_weights(model)
    assert any(not np.array_equal(a, b) for name in first for a, b in zip(first[name], resumed[name]))


@pytest.mark.multibackend
def test_copy_shared_weights_moves_every_shared_layer_exactly():
    fpn, full = small_model("fpn"), small_model("full")
    before = _layer_weights(full)
    copied = copy_shared_weights(fpn, full)
    source, target = _layer_weights(fpn), _layer_weights(full)
    assert copied == list(source)
    assert sum(len(v) for v in source.values()) == len(fpn.weights) == 133
    _assert_layers_equal(target, source)
    occlusion = {name: before[name] for name in set(target) - set(source)}
    assert sorted(occlusion) == [f"occlusion_estimator_{level}" for level in (2, 3, 4, 5, 6)]
    _assert_layers_equal(target, occlusion)


@pytest.mark.multibackend
def test_copy_refuses_layers_of_another_shape():
    narrow = small_model("fpn", search_range=2)
    with pytest.raises(CheckpointError, match="scene_flow_estimator_6"):
        copy_shared_weights(narrow, small_model("fpn"))


@pytest.mark.multibackend
def test_weights_of_another_variant_seed_a_model_and_keep_its_mean_pixel(tmp_path):
    fpn = small_model("fpn", mean_pixel=MEAN_PIXELS["flyingthings3d"])
    path = tmp_path / "fpn.weights.h5"
    run_callbacks.save_network_weights(fpn, path)
    full = _layer_weights(build_model("full", MEAN_PIXELS["kitti"], path, width=SMALL_WIDTH))
    np.testing.assert_allclose(full["preprocessing"][0], MEAN_PIXELS["kitti"], rtol=1e-6)
    _assert_layers_equal(full, _layer_weights(fpn), skip=("preprocessing",))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(recipe="kitti", data_root="/nonexistent"), "fine-tunes the 'flyingthings3d' weights"),
        (dict(recipe="synthetic", variant="fpn", staged=True), "staged start ends with the 'full' variant"),
        (dict(recipe="synthetic", variant="large"), "unknown variant 'large'"),
        (dict(recipe="cityscapes"), "unknown training recipe 'cityscapes'"),
    ],
)
@pytest.mark.multibackend
def test_bad_requests_are_named(tmp_path, kwargs, message):
    with pytest.raises(PWOC3DError, match=message):
        train(output_dir=str(tmp_path), **kwargs)


@pytest.mark.multibackend
def test_missing_data_root_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nonexistent"):
        train(recipe="flyingthings3d", data_root=str(tmp_path / "nonexistent"), output_dir=str(tmp_path / "run"))


@pytest.mark.multibackend
def test_the_recipe_decides_staging_and_a_sized_recipe_follows_the_budget_unless_epochs_are_given():
    from pwoc3d_keras.training.trainer import _run_recipe

    synthetic = get_recipe("synthetic")
    assert _run_recipe("synthetic", {}, "full", None, None, None) == (synthetic, True, False)
    assert _run_recipe("synthetic", {}, "fpn", None, None, None)[1] is False
    assert _run_recipe("synthetic", {}, "full", False, None, None)[1] is False
    # From weights the staged start would drop their occlusion estimators: not by default, on request.
    assert _run_recipe("synthetic", {}, "full", None, "w.h5", None)[1] is False
    assert _run_recipe("synthetic", {}, "full", True, "w.h5", None)[1] is True
    # A loss on the true masks trains the occlusion estimators from the first step: not staged unless asked.
    assert _run_recipe("synthetic", {"occlusion_loss_weight": 3.0}, "full", None, None, None)[1] is False
    assert _run_recipe("synthetic", {"occlusion_loss_weight": 3.0}, "full", True, None, None)[1] is True
    # 20 minutes hold the recipe's 8.5 about twice: epochs of twice its steps, unless steps are given.
    assert _run_recipe("synthetic", {}, "full", None, None, 1200.0) == (synthetic.for_budget(1200.0), True, True)
    assert synthetic.for_budget(1200.0).steps_per_epoch == 2 * synthetic.steps_per_epoch
    assert _run_recipe("synthetic", {"steps_per_epoch": 30}, "full", None, None, 1200.0)[0].steps_per_epoch == 30
    fixed, _, follows = _run_recipe("synthetic", {"epochs": 3}, "full", None, None, 600.0)
    assert fixed == synthetic.with_epochs(3) and (fixed.stage_one_epochs, fixed.boundary_epochs) == (2, (0,))
    assert not follows
    single, staged, _ = _run_recipe("synthetic", {"epochs": 1}, "basic", None, None, None)
    assert (single.epochs, single.stage_one_epochs, staged) == (1, None, False)
    # The authors' recipes are counted in epochs; a budget only cuts them off.
    assert _run_recipe("kitti", {}, "full", None, "w.h5", 600.0)[2] is False


# Large: two networks compiled twice each; under JAX 80 s for logic that is
# the same on every backend.
@pytest.mark.large
def test_a_staged_run_out_of_its_first_share_still_trains_the_full_model(tmp_path):
    recipe = dataclasses.replace(TINY, epochs=3, stage_one_epochs=2, stage_one_time_share=1e-6, boundary_epochs=(0,))
    # Counted in epochs, so that the budget only cuts the run off (one that
    # follows its budget: test_budget_schedule.py).
    model = train(recipe=recipe, output_dir=str(tmp_path), variant="full", width=SMALL_WIDTH, epochs=3,
                  time_budget=60.0 * recipe.time_budget_minutes, verbose=0, run_eagerly=FEW_STEPS_EAGERLY,
                  evaluate=False).model
    assert model.pwoc3d_config.variant == "full"
    # The fpn stage stopped after its first epoch's one step; the full stage ran its epoch.
    assert _log_epochs(tmp_path / STAGE_ONE_FOLDER) == [0]
    assert _log_epochs(tmp_path) == [2]


@pytest.mark.multibackend
@pytest.mark.large_under("jax")
def test_an_occlusion_loss_trains_the_masks_on_the_true_ones_and_the_fpn_stage_goes_without(tmp_path):
    recipe = dataclasses.replace(TINY, occlusion_loss_weight=0.5)
    report = train(recipe=recipe, output_dir=str(tmp_path), variant="full", staged=False, epochs=1, verbose=0,
                   run_eagerly=FEW_STEPS_EAGERLY, width=SMALL_WIDTH, evaluate=False)
    logs = report.history.history
    assert np.isfinite(logs["occlusion_loss"]).all() and logs["occlusion_loss"][0] > 0
    assert np.isfinite(logs["val_occlusion_loss"]).all()
    # The first stage of a staged run has no occlusion output: its losses leave it out.
    fpn = small_model("fpn")
    compile_for_recipe(fpn, recipe, steps_per_epoch=1)
    assert set(fpn.loss) == set(MULTISCALE_KEYS)
    with pytest.raises(PWOC3DError, match="an occlusion loss needs true occlusion masks"):
        train(recipe="kitti", occlusion_loss=0.1, weights="w.h5", output_dir=str(tmp_path / "kitti"))
