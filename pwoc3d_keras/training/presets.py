"""Training recipes: the authors' FlyingThings3D pretraining and KITTI fine-tuning, and a synthetic demo.

A `TrainingPreset` holds everything `trainer.train` needs besides the paths:
the data (which dataset, splits, batch, crop, augmentation), the schedule
(epochs, Adam learning rates per epoch range), the loss and the network's mean
pixel. Learning-rate boundaries are given in epochs, as the authors state
them, and become steps once the number of steps per epoch is known.
"""

import dataclasses

import keras

from pwoc3d_keras.constants import MEAN_PIXELS
from pwoc3d_keras.errors import PWOC3DError

DATASETS = ("synthetic", "flyingthings3d", "kitti")
# "authors" and "paper" are the multi-scale variants of `losses.multiscale_loss`;
# "fine_tuning" is `losses.FineTuningLoss` on the "scene_flow" output.
LOSSES = ("authors", "paper", "fine_tuning")


@dataclasses.dataclass(frozen=True)
class TrainingPreset:
    """A training recipe.

    Attributes:
        name: the preset's name.
        dataset: one of `DATASETS`.
        train_split, val_split: the dataset's splits to train on and to validate on.
        batch_size: samples per step.
        crop_size: (height, width) of the random training crops, multiples of 64, or None.
        epochs: epochs of the full recipe.
        steps_per_epoch: steps per epoch; None for one pass over the training split.
        learning_rates: Adam's rates, one more than `boundary_epochs`.
        boundary_epochs: the epochs at whose start the next rate takes over.
        loss: one of `LOSSES`.
        augment, vertical_flip, temporal_flip: the pipeline's augmentation switches.
        mean_pixel: RGB mean the network subtracts.
        validation_regions: outlier regions of the validation metrics ("all", "bg", "fg").
        pretrained: the preset whose weights this recipe starts from, or None.
        frame_size: synthetic only: (height, width) of the rendered scenes.
        synthetic_size: synthetic only: (train samples, validation samples).
        time_budget_minutes: default wall-clock budget, or None for the full recipe.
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
    time_budget_minutes: float | None = None

    def __post_init__(self):
        if self.dataset not in DATASETS:
            raise PWOC3DError(f"preset {self.name!r}: unknown dataset {self.dataset!r}; choose one of {DATASETS}")
        if self.loss not in LOSSES:
            raise PWOC3DError(f"preset {self.name!r}: unknown loss {self.loss!r}; choose one of {LOSSES}")
        if len(self.learning_rates) != len(self.boundary_epochs) + 1:
            raise PWOC3DError(
                f"preset {self.name!r}: {len(self.learning_rates)} learning rates need "
                f"{len(self.learning_rates) - 1} boundary epochs, got {self.boundary_epochs}"
            )
        if list(self.boundary_epochs) != sorted(self.boundary_epochs):
            raise PWOC3DError(f"preset {self.name!r}: boundary_epochs {self.boundary_epochs} must increase")
        for field in ("batch_size", "epochs"):
            if getattr(self, field) < 1:
                raise PWOC3DError(f"preset {self.name!r}: {field} must be >= 1, got {getattr(self, field)}")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise PWOC3DError(f"preset {self.name!r}: steps_per_epoch must be >= 1, got {self.steps_per_epoch}")

    def learning_rate_schedule(self, steps_per_epoch):
        """Adam's rate as a function of the step: `keras.optimizers.schedules.PiecewiseConstantDecay`.

        The rate changes after step `epoch * steps_per_epoch` of each boundary
        epoch (Keras compares `step > boundary`), i.e. from the second step of
        that epoch on; a one-step lag of no consequence, kept for the
        authors' schedule's exact boundaries.
        """
        if not self.boundary_epochs:
            return float(self.learning_rates[0])
        boundaries = [int(epoch * steps_per_epoch) for epoch in self.boundary_epochs]
        return keras.optimizers.schedules.PiecewiseConstantDecay(boundaries, [float(r) for r in self.learning_rates])


PRESETS = {
    "flyingthings3d": TrainingPreset(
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
    "kitti": TrainingPreset(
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
    # The default: scenes rendered on the fly (fresh ones every step), small
    # enough that a few minutes on two CPU cores visibly beat zero motion. A
    # higher rate than the authors' makes the most of the short budget.
    "synthetic": TrainingPreset(
        name="synthetic",
        dataset="synthetic",
        train_split="train",
        val_split="val",
        batch_size=2,
        crop_size=None,
        epochs=200,
        steps_per_epoch=20,
        learning_rates=(3e-4, 1e-4, 3e-5),
        boundary_epochs=(100, 150),
        loss="authors",
        augment=True,
        vertical_flip=False,
        temporal_flip=True,
        mean_pixel=MEAN_PIXELS["flyingthings3d"],
        validation_regions=("all", "bg", "fg"),
        frame_size=(128, 256),
        synthetic_size=(100_000, 16),
        time_budget_minutes=5.0,
    ),
}


def get_preset(name, **overrides):
    """The preset `name` with `overrides` (fields of `TrainingPreset`) replaced.

    Raises PWOC3DError naming an unknown preset or field.
    """
    if name not in PRESETS:
        raise PWOC3DError(f"unknown training preset {name!r}; choose one of {tuple(PRESETS)}")
    fields = {f.name for f in dataclasses.fields(TrainingPreset)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise PWOC3DError(f"unknown TrainingPreset fields {unknown}; known are {sorted(fields)}")
    return dataclasses.replace(PRESETS[name], **overrides)
