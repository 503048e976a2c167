"""The fit driver: a recipe, a folder and optional weights in; a trained PWOC-3D out.

`train` builds the datasets of a `TrainingRecipe` with `make_dataset`, compiles
Adam with the recipe's learning-rate schedule, its loss and the KITTI metrics on
"scene_flow", and runs `model.fit` with the callbacks of `callbacks.py`; the
output folder then holds the backup (a rerun resumes at the next unfinished
epoch), the best weights, a CSV log and TensorBoard logs. Last, the trained
model is scored on the validation split and pictured (`report.write_report`):
`train` returns that `TrainingReport`, which `pwoc3d train` prints.

Staged start (`staged=True`, or the recipe's `staged`), the authors' advice
for training from scratch: the occlusion estimator is unstable on the weak
features of an untrained network, so the first half of the epochs (or the
recipe's `stage_one_epochs`) trains the "fpn" variant (no occlusion) in
`output_dir/stage_fpn`, then a "full" model receives every
weight the two share (`staging.copy_shared_weights`, checked) and the
remaining epochs train it with occlusion in `output_dir`, the learning-rate
schedule continuing where the first stage's epochs end. With a time budget and
the recipe's `stage_one_time_share`, the first stage stops at that share of the
budget even if its epochs are not done.

A self-supervised recipe trains a `SelfSupervisedPWOC3D` on the images alone
(`self_supervised.py`): no compiled loss or metrics, the best weights by the
validation loss, and a report by photometric error where the validation split
has no ground truth.

A recipe sized to a time budget (the synthetic one) follows it unless epochs
are given (`budget_schedule.py`): the learning rate is set before every step
from the share of the budget spent, the first stage ends at its share, and
epochs of `steps_per_epoch` steps run until the budget is spent.

Several devices or hosts (`distribute`, see `distribution.py`): the models
and optimizers are built under the distribution's scope, the batch size is
the global batch, and only the chief process writes to `output_dir`.
"""

import contextlib
import dataclasses
import functools
import os

import keras

from pwoc3d_keras.constants import VARIANTS
from pwoc3d_keras.contract import PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.io.atomic import check_output_folder
from pwoc3d_keras.io.folder_lock import folder_lock
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig, load_pwoc3d
from pwoc3d_keras.models.loading import rebuilt
from pwoc3d_keras.models.precision import resolve_policy
from pwoc3d_keras.training import backup
from pwoc3d_keras.training.budget_schedule import SHARE_LOG, TICKS, UNBOUNDED_EPOCHS, BudgetSchedule
from pwoc3d_keras.training.callbacks import BACKUP_FOLDER, BEST_MONITOR, ProgressBar, TimeBudget, training_callbacks
from pwoc3d_keras.training.distribution import Distribution, make_distribution
from pwoc3d_keras.training.losses import FineTuningLoss, OcclusionLoss, multiscale_loss
from pwoc3d_keras.training.metrics import scene_flow_metrics
from pwoc3d_keras.training.pipeline import make_dataset
from pwoc3d_keras.training.recipes import FINE_TUNING_LOSS, SELF_SUPERVISED_LOSS, TrainingRecipe, get_recipe
from pwoc3d_keras.training.report import TrainingReport, write_report
from pwoc3d_keras.training.run_settings import check_run_settings, run_settings
from pwoc3d_keras.training.self_supervised import SelfSupervisedLoss, SelfSupervisedPWOC3D
from pwoc3d_keras.training.sources import ImagesOnly, fit_crop_to_frames, recipe_sources
from pwoc3d_keras.training.staging import copy_shared_weights
from pwoc3d_keras.training.threads import set_intra_op_threads

STAGE_ONE_FOLDER = "stage_fpn"
# A loaded network's mean pixel is its training set's; a recipe subtracts its own.
_RECIPE_OWNED_LAYERS = ("preprocessing",)


def build_model(variant, mean_pixel, weights=None, dtype_policy=None, width=1.0, model_class=PWOC3D):
    """A PWOC-3D `variant` with `mean_pixel`, starting from `weights` if given.

    `weights` is anything `load_pwoc3d` reads; its variant may differ from
    `variant` (e.g. "fpn" weights into a "full" model): every layer the two
    share is copied, the rest keeps its initialisation. The mean pixel stays
    `mean_pixel`. `dtype_policy` and `width` as in `PWOC3DConfig`;
    `model_class` makes the model from its config: `PWOC3D`, a subclass
    (`Distribution.model_class`) or the self-supervised one (`_model_class`).
    """
    model = model_class(PWOC3DConfig(variant=variant, mean_pixel=mean_pixel, dtype_policy=dtype_policy, width=width))
    if weights is not None:
        copy_shared_weights(load_pwoc3d(weights), model, skip=_RECIPE_OWNED_LAYERS)
    return model


def compile_for_recipe(model, recipe, steps_per_epoch, initial_step=0, jit_compile="auto", run_eagerly=False,
                       follow_budget=False):
    """Compile `model` with the recipe's optimizer (Adam or AdamW, its schedule and clipping), loss and metrics.

    The loss is the recipe's scene flow loss, plus its `OcclusionLoss` on the
    occlusion output where it has a weight and the model that output. The
    self-supervised loss is the model's own (`SelfSupervisedPWOC3D`): it is
    compiled without a loss or metrics.

    `initial_step` starts the learning-rate schedule there (the second stage of
    a staged run). With `follow_budget` the optimizer's rate is a plain value
    that a `BudgetSchedule` sets before every step. `jit_compile` as
    `keras.Model.compile`. Under mixed_float16 Keras' compile wraps the
    optimizer in a LossScaleOptimizer (float16 gradients underflow without it);
    bfloat16 has float32's range and needs none.
    """
    rate = recipe.rate_at(0.0) if follow_budget else recipe.learning_rate_schedule(steps_per_epoch)
    if recipe.optimizer == "adamw":
        optimizer = keras.optimizers.AdamW(rate, weight_decay=recipe.weight_decay, global_clipnorm=recipe.clipnorm)
    else:
        optimizer = keras.optimizers.Adam(rate, global_clipnorm=recipe.clipnorm)
    if recipe.loss == SELF_SUPERVISED_LOSS:
        if not isinstance(model, SelfSupervisedPWOC3D):
            raise PWOC3DError(
                f"recipe {recipe.name!r} trains with the self-supervised loss, which a SelfSupervisedPWOC3D "
                f"computes; got a {type(model).__name__}"
            )
        # The model's `compute_loss` is the loss, and without ground truth there is nothing to score.
        model.compile(optimizer=optimizer, jit_compile=jit_compile, run_eagerly=run_eagerly)
        return
    if recipe.loss == FINE_TUNING_LOSS:
        losses, loss_weights = {PRED_SCENE_FLOW: FineTuningLoss()}, {PRED_SCENE_FLOW: 1.0}
    else:
        losses, loss_weights = multiscale_loss(recipe.loss, recipe.loss_weights)
    # The first stage of a staged run has no occlusion output to supervise.
    if recipe.occlusion_loss_weight and PRED_OCCLUSION in model.output:
        losses[PRED_OCCLUSION] = OcclusionLoss()
        loss_weights[PRED_OCCLUSION] = recipe.occlusion_loss_weight
    model.compile(
        optimizer=optimizer,
        loss=losses,
        loss_weights=loss_weights,
        metrics={PRED_SCENE_FLOW: scene_flow_metrics(recipe.validation_regions)},
        jit_compile=jit_compile,
        run_eagerly=run_eagerly,
    )
    if initial_step:
        # `model.optimizer`: under mixed_float16 the LossScaleOptimizer around `optimizer`.
        model.optimizer.build(model.trainable_variables)
        model.optimizer.iterations.assign(initial_step)


def build_loss_and_metrics(model, batch):
    """Creates the variables of `model`'s optimizer, compiled loss and metrics from one (inputs, targets) `batch`.

    Without a `tf.distribute` strategy, Keras' TensorFlow trainer creates them
    (the optimizer's moments, the per-output loss trackers, the metrics'
    totals) inside the first trace of the training step, and a `tf.function`
    that creates variables is traced a second time without creating them: the
    first step pays two traces of the whole network. Created here first,
    eagerly, the step is traced once. One forward pass at inference changes no
    weight and the metrics are reset after it, so the run's numbers stay the same.
    """
    inputs, targets = batch
    outputs = model(inputs, training=False)
    model.compute_loss(inputs, targets, outputs, training=False)
    model.compute_metrics(inputs, targets, outputs, sample_weight=None)
    model.reset_metrics()
    model.optimizer.build(model.trainable_variables)


def process_local_copy(model):
    """PWOC-3D `model` rebuilt on this process's devices alone, with its weights (not its optimizer).

    After a run over several processes the weights span the devices of all
    of them, and every computation with them is a collective; the chief
    scores and pictures a copy on its own.
    """
    return rebuilt(model)


def build_datasets(recipe, train_source, val_source, output_keys, seed=0, replicas=1):
    """(training dataset, validation dataset) of a recipe.

    Training batches are shuffled, cropped, augmented and repeated forever;
    validation runs once over the split at batch 1. Synthetic validation
    samples are cached: they are few and rendering them is the slow part.

    With several `replicas` validation batches hold one frame per replica and
    the split's last frames that fill no whole batch are left out (each
    replica needs a frame; the final scores use every frame).

    For the self-supervised loss both datasets hold the images alone
    (`sources.ImagesOnly`), whatever else the sources have.
    """
    if recipe.loss == SELF_SUPERVISED_LOSS:
        train_source, val_source = ImagesOnly(train_source), ImagesOnly(val_source)
    train = make_dataset(
        train_source,
        batch_size=recipe.batch_size,
        crop_size=recipe.crop_size,
        augment=recipe.augment,
        vertical_flip=recipe.vertical_flip,
        temporal_flip=recipe.temporal_flip,
        shuffle=True,
        repeat=True,
        seed=seed,
        output_keys=output_keys,
    )
    val = make_dataset(val_source, batch_size=replicas, output_keys=output_keys, cache=recipe.dataset == "synthetic",
                       drop_remainder=replicas > 1)
    return train, val


@dataclasses.dataclass(frozen=True)
class TrainingRun:
    """What every stage of one run shares: the recipe (overrides applied), its data and the run's options.

    Attributes:
        recipe: the `TrainingRecipe`.
        train_source, val_source: the dataset sequences of `recipe_sources`.
        steps_per_epoch: the recipe's, or one pass over `train_source`.
        seed, verbose, callbacks, jit_compile, run_eagerly: as `train`.
        budget: the run's `TimeBudget` (a cut-off after a number of epochs), or None.
        schedule: the run's `BudgetSchedule` when it follows its time budget, or None.
        distribution: the run's `distribution.Distribution`.
    """

    recipe: TrainingRecipe
    train_source: object
    val_source: object
    steps_per_epoch: int
    seed: int
    verbose: object
    budget: TimeBudget | None
    schedule: BudgetSchedule | None
    callbacks: tuple
    jit_compile: object
    run_eagerly: bool
    distribution: object


def _fit_stage(model, run, output_dir, epochs, initial_epoch, stage_budget=None, stop_share=1.0):
    chief = run.distribution.is_chief
    if chief:
        os.makedirs(output_dir, exist_ok=True)
    train_data, val_data = build_datasets(run.recipe, run.train_source, run.val_source, list(model.output), run.seed,
                                          run.distribution.replicas)
    compile_for_recipe(model, run.recipe, run.steps_per_epoch, initial_epoch * run.steps_per_epoch,
                       run.jit_compile, run.run_eagerly, follow_budget=run.schedule is not None)
    if (keras.backend.backend() == "tensorflow" and run.distribution.name == "none" and not run.run_eagerly
            and run.recipe.loss != SELF_SUPERVISED_LOSS):
        # A strategy's trainer builds them itself; a self-supervised model compiles no loss or metrics.
        for batch in val_data.take(1):
            build_loss_and_metrics(model, batch)
    budget = [b for b in (run.budget, stage_budget) if b is not None]
    first = []
    if run.schedule is not None:
        # First, so that the share it logs reaches the backup and the bar.
        run.schedule.stop_share = stop_share
        first = [run.schedule]
        epochs = UNBOUNDED_EPOCHS
    # Only the chief reports progress: torchrun, like a cluster's log
    # collector, merges every process's output into one stream.
    verbose = run.verbose if chief else 0
    # Keras adds its own bar, of every metric, unless the list holds one.
    progress = [ProgressBar(count_epochs=run.schedule is None)] if verbose else []
    # Without ground truth the best weights are those of the lowest validation loss.
    monitor = "val_loss" if run.recipe.loss == SELF_SUPERVISED_LOSS else BEST_MONITOR
    return model.fit(
        train_data,
        epochs=epochs,
        initial_epoch=initial_epoch,
        steps_per_epoch=run.steps_per_epoch,
        validation_data=val_data,
        callbacks=first + training_callbacks(output_dir, monitor=monitor, is_chief=chief) + budget + progress
        + list(run.callbacks),
        verbose=verbose,
        # The dataset shuffles itself; Keras warns that it ignores its own shuffle.
        shuffle=False,
    )


def _run_recipe(recipe, overrides, variant, staged, weights, time_budget):
    """(recipe with `overrides` (those not None) applied, whether to stage, whether to follow the budget).

    Checked against the run's options. A recipe sized to a time budget
    follows `time_budget` when one is given and the epochs are not
    (`budget_schedule.py`), its epochs lengthened with the budget unless
    `steps_per_epoch` is given (`TrainingRecipe.for_budget`); given epochs,
    it is scaled to them as a whole.
    """
    overrides = {key: value for key, value in overrides.items() if value is not None}
    if not isinstance(recipe, TrainingRecipe):
        recipe = get_recipe(recipe)
    follow_budget = recipe.time_budget_minutes is not None and time_budget is not None and "epochs" not in overrides
    if recipe.time_budget_minutes is not None and "epochs" in overrides:
        recipe = recipe.with_epochs(overrides.pop("epochs"))
    recipe = dataclasses.replace(recipe, **overrides)
    if follow_budget and "steps_per_epoch" not in overrides:
        recipe = recipe.for_budget(time_budget)
    if variant not in VARIANTS:
        raise PWOC3DError(f"unknown variant {variant!r}; choose one of {VARIANTS}")
    if staged is None:
        # The staged start is for training from scratch: from weights, its
        # first stage would drop their occlusion estimators. A loss on the
        # true masks needs those estimators from the first step: staged, they
        # trained for the last quarter only and learned no ranking (AUC
        # 0.37-0.75 against 0.87-0.97 unstaged, docs/training.md).
        staged = recipe.staged and variant == "full" and weights is None and not recipe.occlusion_loss_weight
    if recipe.loss == SELF_SUPERVISED_LOSS and weights is not None:
        # The search term is for a start from scratch: a trained model already
        # matches better than the block matcher, and adapting one with the term
        # lost more than it gained (docs/self-supervised.md).
        recipe = dataclasses.replace(recipe, search_weight=0.0)
    if staged and variant != "full":
        raise PWOC3DError(f"a staged start ends with the 'full' variant; got variant {variant!r}")
    if staged and recipe.epochs < 2:
        raise PWOC3DError(f"a staged start needs at least 2 epochs, got {recipe.epochs}")
    if recipe.pretrained and weights is None:
        raise PWOC3DError(
            f"recipe {recipe.name!r} fine-tunes the {recipe.pretrained!r} weights; pass them as weights (--weights)"
        )
    return recipe, staged, follow_budget


def train(
    recipe="synthetic",
    output_dir="runs/synthetic",
    data_root=None,
    variant="full",
    weights=None,
    epochs=None,
    steps_per_epoch=None,
    batch_size=None,
    loss=None,
    occlusion_loss=None,
    visibility=None,
    staged=None,
    time_budget=None,
    seed=0,
    verbose="auto",
    callbacks=(),
    jit_compile="auto",
    run_eagerly=False,
    dtype_policy=None,
    distribute="none",
    width=1.0,
    evaluate=True,
):
    """Train PWOC-3D with a recipe; resume if `output_dir` holds a backup.

    Args:
        recipe: a name of `recipes.RECIPES` ("synthetic", "flyingthings3d", "kitti"),
            or a `TrainingRecipe`.
        output_dir: the run's folder (layout in `callbacks.py`).
        data_root: the dataset's folder (not needed for "synthetic").
        variant: one of `constants.VARIANTS`.
        weights: initial weights, anything `load_pwoc3d` reads; required by
            recipes that fine-tune (`recipe.pretrained`).
        epochs, steps_per_epoch, batch_size, loss: override the recipe's
            (`loss`: "authors", "paper" or "fine_tuning").
        occlusion_loss: the weight of a loss on the true occlusion masks
            (`losses.OcclusionLoss`, a departure from the paper's label-free
            masks; synthetic scenes only), or None for the recipe's (0: none).
        visibility: the self-supervised loss's visibility source
            (`recipes.VISIBILITY_SOURCES`), or None for the recipe's.
        staged: train "fpn" for the first half of the epochs (or the recipe's
            `stage_one_epochs`), then "full" (see the module docstring); needs
            `variant="full"`. None: the recipe's `staged` for the "full" variant
            trained from scratch (without `weights`) and without an occlusion loss.
        time_budget: seconds of wall-clock time after which training stops at
            the end of a step (the epoch still validates and is backed up), or None.
            A recipe sized to a budget (`time_budget_minutes`) follows it unless
            `epochs` is given (`budget_schedule.BudgetSchedule`: the rate and the
            stages by the share of the budget spent, epochs of `steps_per_epoch`
            until it ends; a resumed run goes on from the share it had reached
            for the rest of the budget); given `epochs`, the recipe is scaled to
            them (`TrainingRecipe.with_epochs`) and the budget only cuts it off.
        seed: seed of the initial weights, the shuffle, crops, augmentation
            and synthetic scenes (`keras.utils.set_random_seed`, so it also
            seeds Python's, NumPy's and the backend's global generators).
        verbose: as `keras.Model.fit`.
        callbacks: further Keras callbacks, run after the driver's own.
        jit_compile, run_eagerly: as `keras.Model.compile` (eager steps skip
            the minutes a CPU spends compiling the full model, for tiny runs).
        dtype_policy: "float32", "mixed_bfloat16" or "mixed_float16" (loss
            scaling added), or None for Keras' global policy.
        distribute: one of `constants.DISTRIBUTIONS`, or a `Distribution`
            made by `make_distribution`; the batch size is then the global
            batch. Only the chief process writes `output_dir`.
        width: `PWOC3DConfig.width` of the network (1.0, the paper's, for
            the authors' weights).
        evaluate: score the trained model on the validation split and write
            `results.txt` and pictures (the chief only; `report.write_report`).

    Returns:
        The run's `report.TrainingReport`: the model, the history of its last
        fit and, with `evaluate`, the scores, the table and the pictures.

    Raises:
        PWOC3DError: an unknown recipe, variant, loss or distribution, a
            staged run of another variant, a fine-tuning recipe without
            `weights`, a distribution the backend lacks, a batch size that does
            not split over the replicas, an `output_dir` that is a file, or
            one that another process is training into (`io.folder_lock`).
        FormatError: `output_dir` holds a backup none of whose generations is usable.
        StorageError: the disk refused a write (nothing finished is lost).
        FileNotFoundError: `data_root` or `weights` is missing.
    """
    distribution = distribute if isinstance(distribute, Distribution) else make_distribution(distribute)
    overrides = {"epochs": epochs, "steps_per_epoch": steps_per_epoch, "batch_size": batch_size, "loss": loss,
                 "occlusion_loss_weight": occlusion_loss, "visibility": visibility}
    recipe, staged, follow_budget = _run_recipe(recipe, overrides, variant, staged, weights, time_budget)
    set_intra_op_threads(recipe.intra_op_threads)
    # The initial weights come from Keras' global seed: without this, two runs
    # of one seed start from different weights and differ by more than the seed.
    keras.utils.set_random_seed(seed)
    distribution.check_batch_size(recipe.batch_size)
    check_output_folder(output_dir, "training output")
    train_source, val_source = recipe_sources(recipe, data_root, seed)
    recipe = fit_crop_to_frames(recipe, train_source)
    run = TrainingRun(
        recipe=recipe,
        train_source=train_source,
        val_source=val_source,
        steps_per_epoch=recipe.steps_per_epoch or max(1, len(train_source) // recipe.batch_size),
        seed=seed,
        verbose=verbose,
        budget=TimeBudget(time_budget, distribution.any_process) if time_budget is not None and not follow_budget
        else None,
        schedule=_budget_schedule(recipe, time_budget, output_dir, distribution) if follow_budget else None,
        callbacks=tuple(callbacks),
        jit_compile=jit_compile,
        run_eagerly=run_eagerly,
        distribution=distribution,
    )
    # Only the chief writes, so only the chief holds the folder.
    lock = folder_lock(output_dir, "the run") if distribution.is_chief else contextlib.nullcontext()
    with lock:
        settings = run_settings(recipe, variant, staged, resolve_policy(dtype_policy), distribution, width)
        check_run_settings(output_dir, settings, write=distribution.is_chief)
        with distribution.scope():
            model, history = _train_stages(run, output_dir, variant, staged, weights, dtype_policy, width)
        if not (evaluate and distribution.is_chief):
            return TrainingReport(model, history, output_dir)
        if distribution.processes > 1:
            model = process_local_copy(model)
        return write_report(model, history, recipe, val_source, output_dir, verbose=1 if verbose else 0)


def _first_backup(folder):
    """The newest backed-up generation in `folder` (or the error of a damaged one), None if it has none."""
    return next(backup.committed_generations(folder), None)


def _budget_schedule(recipe, seconds, output_dir, distribution):
    """The run's `BudgetSchedule`: a resumed run goes on from the share its newest backup reached.

    It then has the rest of the budget: (1 - share) times `seconds`.
    """
    share = 0.0
    for folder in (output_dir, os.path.join(output_dir, STAGE_ONE_FOLDER)):
        generation = _first_backup(os.path.join(folder, BACKUP_FOLDER))
        if generation is not None and not isinstance(generation, Exception) and generation.record.get("log"):
            share = float(generation.record["log"][-1].get(SHARE_LOG, 0.0))
            break
    # A finished run's rerun (share 1) trains one last tick rather than none.
    share = min(share, 1.0 - 1.0 / TICKS)
    return BudgetSchedule(seconds * (1.0 - share), recipe.rate_at, share, distribution.any_process)


def _model_class(run, variant):
    """The class (or constructor) of the run's `variant` model: the distribution's, or the self-supervised one.

    Only the "full" variant has occlusion masks; the others weigh the
    self-supervised loss by the geometric visibility whatever the recipe says.
    """
    model_class = run.distribution.model_class
    if run.recipe.loss != SELF_SUPERVISED_LOSS:
        return model_class
    if model_class is not PWOC3D:
        raise PWOC3DError(
            f"--distribute {run.distribution.name} trains its own model class ({model_class.__name__}); "
            f"the self-supervised loss needs SelfSupervisedPWOC3D: run it on one host"
        )
    visibility = run.recipe.visibility if variant == "full" else "geometric"
    loss = SelfSupervisedLoss(visibility=visibility, search_weight=run.recipe.search_weight,
                              search_level=run.recipe.search_level)
    return functools.partial(SelfSupervisedPWOC3D, loss=loss)


def _train_stages(run, output_dir, variant, staged, weights, dtype_policy, width):
    recipe = run.recipe
    first_epoch = (recipe.stage_one_epochs or recipe.epochs // 2) if staged else 0
    # Following the budget, the first stage ends at its share of it (half without one).
    stop_share = recipe.stage_one_time_share or 0.5
    # Once the full stage has backed up an epoch, the first stage is over: a
    # rerun, one with more epochs too, resumes the full model from its backup.
    staged = staged and _first_backup(os.path.join(output_dir, BACKUP_FOLDER)) is None
    first_variant = "fpn" if staged else variant
    model = build_model(first_variant, recipe.mean_pixel, weights, dtype_policy, width,
                        _model_class(run, first_variant))
    if staged:
        # The first stage's own deadline keeps time for the second, so a slow
        # machine still ends with the occlusion-aware model.
        stage_budget = None
        if run.budget is not None and recipe.stage_one_time_share is not None:
            stage_budget = TimeBudget(run.budget.seconds * recipe.stage_one_time_share, run.distribution.any_process)
        history = _fit_stage(model, run, os.path.join(output_dir, STAGE_ONE_FOLDER), first_epoch, initial_epoch=0,
                             stage_budget=stage_budget, stop_share=stop_share)
        if any(clock is not None and clock.stopped for clock in (run.budget, run.schedule)):
            return model, history
        if run.schedule is not None:
            first_epoch = history.epoch[-1] + 1
        full = build_model("full", recipe.mean_pixel, dtype_policy=dtype_policy, width=width,
                           model_class=_model_class(run, "full"))
        copy_shared_weights(model, full)
        model = full
    history = _fit_stage(model, run, output_dir, recipe.epochs, initial_epoch=first_epoch)
    return model, history
