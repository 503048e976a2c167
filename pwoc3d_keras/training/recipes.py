"""Training recipes: the authors' FlyingThings3D pretraining and KITTI fine-tuning, and a synthetic demo.

A `TrainingRecipe` holds everything `trainer.train` needs besides the paths:
the data (which dataset, splits, batch, crop, augmentation), the schedule
(epochs, Adam learning rates per epoch range), the loss and the network's mean
pixel. Learning-rate boundaries are given in epochs, as the authors state
them, and become steps once the number of steps per epoch is known.
"""

import dataclasses
import math

from pwoc3d_keras.constants import MEAN_PIXELS, TRAINING_DATASETS
from pwoc3d_keras.errors import PWOC3DError

# "authors" and "paper" are the multi-scale variants of `losses.multiscale_loss`;
# FINE_TUNING_LOSS is `losses.FineTuningLoss` on the scene flow output;
# SELF_SUPERVISED_LOSS is `self_supervised.SelfSupervisedLoss`, which reads the images only.
FINE_TUNING_LOSS = "fine_tuning"
SELF_SUPERVISED_LOSS = "self_supervised"
LOSSES = ("authors", "paper", FINE_TUNING_LOSS, SELF_SUPERVISED_LOSS)
OPTIMIZERS = ("adam", "adamw")
# "piecewise": constant rates changing at the boundary epochs (the authors').
# "warmup_cosine": from 0 linearly up to learning_rates[0] until the one boundary
# epoch, then along a half cosine down to learning_rates[1] at the last epoch.
SCHEDULES = ("piecewise", "warmup_cosine")
# The training datasets with true occlusion masks (`contract.GT_OCCLUSION`).
OCCLUSION_DATASETS = ("synthetic",)
# Where the self-supervised loss's visibility weights come from (`self_supervised.py`):
# "geometric", the estimate's own z-buffer (`visibility.projected_visibility`, every
# variant); "network", the full variant's occlusion masks. Here rather than there, so
# that the command line's parser, which reads the recipes, starts without Keras.
VISIBILITY_SOURCES = ("geometric", "network")


@dataclasses.dataclass(frozen=True)
class TrainingRecipe:
    """A training recipe.

    Attributes:
        name: the recipe's name.
        dataset: one of `constants.TRAINING_DATASETS`.
        train_split, val_split: the dataset's splits to train on and to validate on.
        batch_size: samples per step.
        crop_size: (height, width) of the random training crops, multiples of 64, or None.
        epochs: epochs of the full recipe.
        steps_per_epoch: steps per epoch; None for one pass over the training split.
        learning_rates: the optimizer's rates, one more than `boundary_epochs`;
            with the "warmup_cosine" schedule, (peak, final).
        boundary_epochs: the epochs at whose start the next rate takes over;
            with "warmup_cosine", the one epoch at which the warm-up ends.
        loss: one of `LOSSES`.
        loss_weights: weights of levels 6, 5, 4, 3 and refined 2 replacing the
            multi-scale loss's own, or None.
        schedule: one of `SCHEDULES`.
        optimizer: one of `OPTIMIZERS`; "adamw" decays the weights by
            `weight_decay` times the rate at every step (decoupled).
        clipnorm: the global gradient norm above which gradients are scaled down, or None.
        augment, vertical_flip, temporal_flip: the pipeline's augmentation switches.
        mean_pixel: RGB mean the network subtracts.
        validation_regions: outlier regions of the validation metrics ("all", "bg", "fg").
        pretrained: the recipe whose weights this recipe starts from, or None.
        frame_size: synthetic only: (height, width) of the rendered scenes.
        synthetic_size: synthetic only: (train samples, validation samples).
        synthetic_train_scenes: synthetic only: `SceneOptions` fields of the
            training scenes as (name, value) pairs; the held-out split keeps
            the defaults, so every recipe scores the same scenes.
        time_budget_minutes: default wall-clock budget, or None for the full recipe.
            A run of a recipe with one follows its budget (`trainer.train`): the
            rate and the stages are functions of the share of the budget spent
            (`rate_at`, `stage_one_time_share`), so that any budget, and a slow
            hour, ends at the final rate.
        staged: train the "full" variant with a staged start (`trainer.train`) by default.
        stage_one_epochs: epochs of a staged start's first ("fpn") stage; None for half.
        stage_one_time_share: with a time budget, the share of it after which the
            first stage ends (when the run follows its budget, exactly then;
            otherwise even if its epochs are not done); None for no limit.
        occlusion_loss_weight: the weight of `losses.OcclusionLoss` on the true
            occlusion masks, or 0 for none (the paper's label-free masks). Only
            for datasets that have them (the synthetic scenes), without a
            temporal flip (which leaves left t's masks unknown).
        visibility: self-supervised loss only: where its visibility weights come
            from, one of `self_supervised.VISIBILITY_SOURCES`.
        search_level: self-supervised loss only: the pyramid level of its block
            matcher's exhaustive search (`block_matching.search_target`), whose
            ranges are in that level's pixels; one level coarser doubles them.
        search_weight: self-supervised loss only: the weight of its search term
            (0 leaves it out; `trainer.train` does so for a run from weights).
        intra_op_threads: TensorFlow only: the threads one CPU operation may use
            (`threads.set_intra_op_threads`, applied by `trainer.train`), or None
            for TensorFlow's default of every core.
    """

    name: str
    dataset: str
    train_split: str
    val_split: str
    batch_size: int
    crop_size: tuple | None
    epochs: int
    steps_per_epoch: int | None
    learning_rates: tuple
    boundary_epochs: tuple
    loss: str
    augment: bool
    vertical_flip: bool
    temporal_flip: bool
    mean_pixel: tuple
    validation_regions: tuple = ("all",)
    pretrained: str | None = None
    frame_size: tuple | None = None
    synthetic_size: tuple | None = None
    synthetic_train_scenes: tuple = ()
    time_budget_minutes: float | None = None
    loss_weights: tuple | None = None
    schedule: str = "piecewise"
    optimizer: str = "adam"
    weight_decay: float = 0.0
    clipnorm: float | None = None
    staged: bool = False
    stage_one_epochs: int | None = None
    stage_one_time_share: float | None = None
    intra_op_threads: int | None = None
    occlusion_loss_weight: float = 0.0
    visibility: str = "geometric"
    search_level: int = 2
    search_weight: float = 1.0

    def __post_init__(self):
        if self.dataset not in TRAINING_DATASETS:
            raise PWOC3DError(
                f"recipe {self.name!r}: unknown dataset {self.dataset!r}; choose one of {TRAINING_DATASETS}"
            )
        if self.loss not in LOSSES:
            raise PWOC3DError(f"recipe {self.name!r}: unknown loss {self.loss!r}; choose one of {LOSSES}")
        if len(self.learning_rates) != len(self.boundary_epochs) + 1:
            raise PWOC3DError(
                f"recipe {self.name!r}: {len(self.learning_rates)} learning rates need "
                f"{len(self.learning_rates) - 1} boundary epochs, got {self.boundary_epochs}"
            )
        for field, choices in (("schedule", SCHEDULES), ("optimizer", OPTIMIZERS)):
            value = getattr(self, field)
            if value not in choices:
                raise PWOC3DError(f"recipe {self.name!r}: unknown {field} {value!r}; choose one of {choices}")
        if self.schedule == "warmup_cosine" and not (
            len(self.boundary_epochs) == 1 and 0 <= self.boundary_epochs[0] < self.epochs
        ):
            raise PWOC3DError(
                f"recipe {self.name!r}: the warmup_cosine schedule needs (peak, final) rates and one warm-up "
                f"epoch before the last ({self.epochs}); got {self.learning_rates} and {self.boundary_epochs}"
            )
        if self.weight_decay and self.optimizer != "adamw":
            raise PWOC3DError(f"recipe {self.name!r}: weight_decay needs the 'adamw' optimizer, got {self.optimizer!r}")
        if self.loss_weights is not None and (self.loss == FINE_TUNING_LOSS or len(self.loss_weights) != 5):
            raise PWOC3DError(
                f"recipe {self.name!r}: loss_weights are the 5 weights of a multi-scale loss (levels 6..2); "
                f"got {self.loss_weights} with loss {self.loss!r}"
            )
        if self.clipnorm is not None and self.clipnorm <= 0:
            raise PWOC3DError(f"recipe {self.name!r}: clipnorm must be > 0 or None, got {self.clipnorm}")
        if list(self.boundary_epochs) != sorted(self.boundary_epochs):
            raise PWOC3DError(f"recipe {self.name!r}: boundary_epochs {self.boundary_epochs} must increase")
        for field in ("batch_size", "epochs"):
            if getattr(self, field) < 1:
                raise PWOC3DError(f"recipe {self.name!r}: {field} must be >= 1, got {getattr(self, field)}")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise PWOC3DError(f"recipe {self.name!r}: steps_per_epoch must be >= 1, got {self.steps_per_epoch}")
        if self.stage_one_time_share is not None and not 0 < self.stage_one_time_share < 1:
            raise PWOC3DError(
                f"recipe {self.name!r}: stage_one_time_share must be in (0, 1), got {self.stage_one_time_share}"
            )
        if self.intra_op_threads is not None and self.intra_op_threads < 1:
            raise PWOC3DError(
                f"recipe {self.name!r}: intra_op_threads must be >= 1 or None, got {self.intra_op_threads}"
            )
        if self.occlusion_loss_weight < 0:
            raise PWOC3DError(
                f"recipe {self.name!r}: occlusion_loss_weight must be >= 0, got {self.occlusion_loss_weight}"
            )
        if self.occlusion_loss_weight and (self.dataset not in OCCLUSION_DATASETS or self.temporal_flip):
            raise PWOC3DError(
                f"recipe {self.name!r}: an occlusion loss needs true occlusion masks, which only "
                f"{OCCLUSION_DATASETS} have, and no temporal flip; got dataset {self.dataset!r}"
                + (" with a temporal flip" if self.temporal_flip else "")
            )
        if self.loss == SELF_SUPERVISED_LOSS and (self.occlusion_loss_weight or self.loss_weights is not None):
            raise PWOC3DError(
                f"recipe {self.name!r}: the self-supervised loss reads no ground truth and has its own level "
                f"weights; it takes no occlusion loss or loss_weights"
            )
        if self.visibility not in VISIBILITY_SOURCES:
            raise PWOC3DError(
                f"recipe {self.name!r}: unknown visibility {self.visibility!r}; choose one of {VISIBILITY_SOURCES}"
            )
        if self.search_weight < 0:
            raise PWOC3DError(f"recipe {self.name!r}: search_weight must be >= 0, got {self.search_weight}")
        if not 1 <= self.search_level <= 6:
            raise PWOC3DError(
                f"recipe {self.name!r}: search_level must be a pyramid level in 1..6, got {self.search_level}"
            )
        if self.stage_one_epochs is not None and not 1 <= self.stage_one_epochs < self.epochs:
            raise PWOC3DError(
                f"recipe {self.name!r}: stage_one_epochs must be in [1, {self.epochs}), got {self.stage_one_epochs}"
            )

    def with_epochs(self, epochs):
        """This recipe over `epochs` epochs, its boundary epochs and first stage scaled alike.

        Boundaries stay before the last epoch; the first stage keeps at least
        one epoch and leaves one to the second (none with a single epoch).
        """
        factor = epochs / self.epochs
        boundaries = tuple(max(0, min(epochs - 1, round(epoch * factor))) for epoch in self.boundary_epochs)
        stage_one = self.stage_one_epochs
        if stage_one is not None:
            stage_one = None if epochs < 2 else min(epochs - 1, max(1, round(stage_one * factor)))
        return dataclasses.replace(self, epochs=epochs, boundary_epochs=boundaries, stage_one_epochs=stage_one)

    def for_budget(self, seconds):
        """This recipe for a run that follows a budget of `seconds`: its epochs lengthened with the budget.

        Every epoch ends with a validation and a backup, about 8 % of an
        epoch of the synthetic recipe's 100 steps on 2 cores
        (`benchmarks/epoch_end.py`). `steps_per_epoch` is multiplied by the
        number of the recipe's own budgets (`time_budget_minutes`) that
        `seconds` holds, rounded, at least 1, so that a run N times as long
        ends about as many epochs as the recipe's own rather than N times as
        many. A recipe without a budget or a fixed epoch length is returned
        as it is.
        """
        if self.time_budget_minutes is None or self.steps_per_epoch is None:
            return self
        budgets = max(1, round(seconds / (60.0 * self.time_budget_minutes)))
        return dataclasses.replace(self, steps_per_epoch=self.steps_per_epoch * budgets)

    def rate_at(self, share):
        """The learning rate after `share` (0 to 1) of the schedule, as a Python float.

        The same curve as `learning_rate_schedule` with the share of all steps
        (`step / (epochs * steps_per_epoch)`): "warmup_cosine" rises linearly
        from 0 to the peak over the warm-up epochs' share and follows a half
        cosine down to the final rate at share 1; "piecewise" changes rate once
        the share exceeds each boundary epoch's. A run that follows its time
        budget sets the rate from the share of the budget spent
        (`budget_schedule.BudgetSchedule`).
        """
        share = min(max(float(share), 0.0), 1.0)
        if self.schedule == "warmup_cosine":
            peak, final = (float(rate) for rate in self.learning_rates)
            warmup = self.boundary_epochs[0] / self.epochs
            if share < warmup:
                return peak * share / warmup
            progress = (share - warmup) / (1.0 - warmup)
            return final + (peak - final) * 0.5 * (1.0 + math.cos(math.pi * progress))
        passed = sum(share > epoch / self.epochs for epoch in self.boundary_epochs)
        return float(self.learning_rates[passed])

    def learning_rate_schedule(self, steps_per_epoch):
        """The rate as a function of the step.

        "piecewise": `keras.optimizers.schedules.PiecewiseConstantDecay`. The
        rate changes after step `epoch * steps_per_epoch` of each boundary
        epoch (Keras compares `step > boundary`), i.e. from the second step of
        that epoch on; a one-step lag of no consequence, kept for the
        authors' schedule's exact boundaries.
        "warmup_cosine": `keras.optimizers.schedules.CosineDecay` with its
        linear warm-up from 0.
        """
        # Imported here, not at the top: the command line's parser reads the
        # recipes and must start without Keras (and TensorFlow).
        import keras

        if self.schedule == "warmup_cosine":
            peak, final = (float(rate) for rate in self.learning_rates)
            warmup_steps = int(self.boundary_epochs[0] * steps_per_epoch)
            return keras.optimizers.schedules.CosineDecay(
                0.0, self.epochs * steps_per_epoch - warmup_steps, alpha=final / peak,
                warmup_target=peak, warmup_steps=warmup_steps,
            )
        if not self.boundary_epochs:
            return float(self.learning_rates[0])
        boundaries = [int(epoch * steps_per_epoch) for epoch in self.boundary_epochs]
        return keras.optimizers.schedules.PiecewiseConstantDecay(boundaries, [float(r) for r in self.learning_rates])


RECIPES = {
    "flyingthings3d": TrainingRecipe(
        name="flyingthings3d",
        dataset="flyingthings3d",
        train_split="train",
        val_split="val",
        batch_size=2,
        crop_size=(512, 960),
        epochs=100,
        steps_per_epoch=None,
        learning_rates=(1e-4, 5e-5, 1e-5),
        boundary_epochs=(65, 85),
        loss="authors",
        augment=True,
        vertical_flip=True,
        temporal_flip=True,
        mean_pixel=MEAN_PIXELS["flyingthings3d"],
    ),
    # Batch 1 and no crop: the authors crop only when batching, which KITTI's
    # slightly different frame sizes would otherwise prevent.
    "kitti": TrainingRecipe(
        name="kitti",
        dataset="kitti",
        train_split="train",
        val_split="val",
        batch_size=1,
        crop_size=None,
        epochs=125,
        steps_per_epoch=None,
        learning_rates=(5e-5, 1e-5),
        boundary_epochs=(100,),
        loss="fine_tuning",
        augment=True,
        vertical_flip=False,
        temporal_flip=False,
        mean_pixel=MEAN_PIXELS["kitti"],
        validation_regions=("all", "bg", "fg"),
        pretrained="flyingthings3d",
    ),
    # The default, sized to 10 minutes of wall time on two CPU cores (8.5 of
    # them training; the rest starts up, scores and draws): fresh scenes every
    # step, one scene a step (a step of batch 1 costs 0.55 of one of batch 2
    # here, and in the same minutes twice the steps learned more than half
    # as many of batch 2), the staged start (fpn for the first 75 % of the
    # budget, so that the full stage always runs), AdamW with a warm-up and a
    # cosine decay, both by the share of the budget spent (so that a run ends
    # at the final rate on any hour), and clipping (docs/training.md has the
    # measurements behind each choice). The training scenes hold more
    # objects, larger sideways motions and a wider range of texture contrast
    # than the held-out ones: with the held-out options the flow did not
    # start to match within the budget. No photometric augmentation and no
    # temporal flip: on these low-contrast textures the authors' augmentation
    # (contrast down to 0.2x, noise up to 0.04) kept a 1000-step run at the
    # mean estimate, where the same run without it learned to match. One
    # thread per TensorFlow operation: at this size an operation is too small
    # to split over the cores, and a step runs a third faster (threads.py).
    # With `--epochs`, the run counts 13 epochs of the schedule instead, the
    # fpn stage 11 of them: what filled the 8.5 minutes on the slower of our
    # two machines (0.4.1).
    # A peak rate of 7e-4 (0.4.2): at 1e-3 the flow started to match after
    # 700 to 1,100 steps depending on the seed, at 5e-4 after 500 to 700 but
    # the disparity learned more slowly; 7e-4 gets most of both.
    "synthetic": TrainingRecipe(
        name="synthetic",
        dataset="synthetic",
        train_split="train",
        val_split="val",
        batch_size=1,
        crop_size=None,
        epochs=13,
        steps_per_epoch=100,
        learning_rates=(7e-4, 1e-5),
        boundary_epochs=(1,),
        loss="authors",
        augment=False,
        vertical_flip=False,
        temporal_flip=False,
        mean_pixel=MEAN_PIXELS["flyingthings3d"],
        validation_regions=("all", "bg", "fg"),
        frame_size=(128, 256),
        synthetic_size=(100_000, 16),
        synthetic_train_scenes=(
            ("num_objects", (6, 14)), ("object_shift", 0.04), ("texture_contrast", (0.12, 0.35)),
        ),
        time_budget_minutes=8.5,
        schedule="warmup_cosine",
        optimizer="adamw",
        weight_decay=1e-4,
        clipnorm=1.0,
        staged=True,
        stage_one_epochs=11,
        stage_one_time_share=0.75,
        intra_op_threads=1,
    ),
}


# Self-supervised training (self_supervised.py): the images are the only data.
# "self-supervised" trains on the user's stereo sequences (--data-root, the
# layouts of `inference.inputs`, or a folder of such folders), the last tenth
# of the samples held out (at most 16); crops of 256 x 512 (smaller frames
# train whole, cut to multiples of 64). No photometric augmentation by
# default, for the synthetic recipe's reason (on low-contrast textures its
# noise and contrast drop held training at the mean estimate); with
# `augment=True` one draw is applied to all four images, so that they stay
# consistent with each other and the loss compares like with like. Its
# budget, schedule and staged start are the synthetic recipe's, with a lower
# peak rate (2e-4): its first use is adapting a trained model to the user's
# domain (`--weights`, a run that is not staged), which a from-scratch rate
# would first undo. "self-supervised-synthetic" is the synthetic recipe read
# as if its scenes had no ground truth (the held-out scenes' ground truth only
# scores the result), over 20 minutes: what docs/self-supervised.md measures.
RECIPES["self-supervised"] = dataclasses.replace(
    RECIPES["synthetic"],
    name="self-supervised",
    dataset="sequences",
    crop_size=(256, 512),
    learning_rates=(2e-4, 1e-5),
    search_level=3,
    loss=SELF_SUPERVISED_LOSS,
    mean_pixel=MEAN_PIXELS["kitti"],
    validation_regions=("all",),
    frame_size=None,
    synthetic_size=None,
    synthetic_train_scenes=(),
)
RECIPES["self-supervised-synthetic"] = dataclasses.replace(
    RECIPES["synthetic"],
    name="self-supervised-synthetic",
    loss=SELF_SUPERVISED_LOSS,
    time_budget_minutes=18.5,
)


def get_recipe(name, **overrides):
    """The recipe `name` with `overrides` (fields of `TrainingRecipe`) replaced.

    Raises PWOC3DError naming an unknown recipe or field.
    """
    if name not in RECIPES:
        raise PWOC3DError(f"unknown training recipe {name!r}; choose one of {tuple(RECIPES)}")
    fields = {f.name for f in dataclasses.fields(TrainingRecipe)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise PWOC3DError(f"unknown TrainingRecipe fields {unknown}; known are {sorted(fields)}")
    return dataclasses.replace(RECIPES[name], **overrides)
