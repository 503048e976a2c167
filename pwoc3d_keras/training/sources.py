"""The dataset sequences of a training recipe or an evaluation run."""

import dataclasses
import os

from pwoc3d_keras.constants import DATASETS, SIZE_MULTIPLE
from pwoc3d_keras.contract import BACKWARD_KEYS, GT_OCCLUSION, IMAGE_KEYS, SAMPLE_KEYS, TRAINING_KEYS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.training.recipes import RECIPES, SELF_SUPERVISED_LOSS

# The held-out synthetic scenes: one seed that no training run uses, so that
# every run (and `pwoc3d evaluate --dataset synthetic`) scores the same samples.
SYNTHETIC_VALIDATION_SEED = 1_000_000
# A folder of stereo sequences holds out its last samples for validation: this
# share of them, at least one and at most SEQUENCE_VALIDATION_MAX (validation
# runs every epoch, at the frames' full size).
SEQUENCE_VALIDATION_SHARE = 0.1
SEQUENCE_VALIDATION_MAX = 16


class ImagesOnly:
    """A dataset sequence seen through its four images alone: what self-supervised training may read.

    `ImagesOnly(source)[i]` holds the `IMAGE_KEYS` of `source[i]` and nothing
    else, and `sample_keys` says so, so that no ground truth of `source`
    reaches a pipeline built on it.
    """

    sample_keys = IMAGE_KEYS

    def __init__(self, source):
        self.source = source
        self.names = source.names

    def __len__(self):
        return len(self.source)

    def __getitem__(self, index):
        sample = self.source[index]
        return {key: sample[key] for key in IMAGE_KEYS}


def _sequence_split(data_root, split):
    """The "train" or "val" samples of a folder of stereo sequences (`inputs.sequence_collection_samples`).

    "val" is the last `SEQUENCE_VALIDATION_SHARE` of the samples (at least
    one, at most `SEQUENCE_VALIDATION_MAX`), "train" the rest: consecutive samples share a frame, so a held-out
    stretch at the end keeps the two apart but at its one boundary.
    """
    from pwoc3d_keras.inference.inputs import ImageSamples, sequence_collection_samples

    if split not in ("train", "val"):
        raise PWOC3DError(f"unknown sequences split {split!r}; expected 'train' or 'val'")
    samples = sequence_collection_samples(data_root)
    if len(samples) < 2:
        raise PWOC3DError(
            f"{data_root}: {len(samples)} sample (two consecutive frames); training needs at least 2, "
            f"one of them held out"
        )
    held_out = min(SEQUENCE_VALIDATION_MAX, max(1, round(len(samples) * SEQUENCE_VALIDATION_SHARE)))
    return ImageSamples(samples[-held_out:] if split == "val" else samples[:-held_out])


def dataset_split(dataset, split, data_root=None, ground_truth="occ", synthetic_shape=None, seed=0,
                  scene_options=None, sample_keys=None):
    """The sequence of one split of `dataset`.

    Args:
        dataset: one of `constants.DATASETS`, or "sequences" (a folder of stereo
            sequences, images only).
        split: the dataset's split name; for "synthetic", "val" is the fixed
            held-out set (seed `SYNTHETIC_VALIDATION_SEED`) and "train" the
            scenes of `seed`; for "sequences", "val" the last tenth of the
            samples (at most 16) and "train" the rest (`_sequence_split`).
        data_root: the dataset's folder (as its reader expects); unused for "synthetic".
        ground_truth: KITTI only, "occ" or "noc".
        synthetic_shape: synthetic only, (number of samples, height, width); by
            default the held-out set of the "synthetic" recipe (its validation
            size and frame size), which `pwoc3d evaluate` scores.
        seed: synthetic training scenes' seed.
        scene_options: synthetic training scenes only, a dict of `SceneOptions`
            fields; the held-out split always uses the defaults.
        sample_keys: synthetic only, the keys a sample holds (`SyntheticScenes`);
            None for all.

    Raises:
        PWOC3DError: an unknown dataset or split, a missing `data_root`, or a
            training seed equal to the held-out one.
        FileNotFoundError: `data_root` or a folder the split needs is missing.
    """
    if dataset == "synthetic":
        from pwoc3d_keras.data.synthetic import SyntheticScenes

        if split not in ("train", "val"):
            raise PWOC3DError(f"unknown synthetic split {split!r}; expected 'train' or 'val'")
        if split == "train" and seed == SYNTHETIC_VALIDATION_SEED:
            raise PWOC3DError(f"seed {seed} is the held-out synthetic scenes' seed; choose another")
        if split == "val" and scene_options:
            raise PWOC3DError(f"the held-out synthetic scenes keep the default scene options; got {scene_options}")
        if synthetic_shape is None:
            recipe = RECIPES["synthetic"]
            synthetic_shape = (recipe.synthetic_size[1], *recipe.frame_size)
        num_samples, height, width = synthetic_shape
        split_seed = SYNTHETIC_VALIDATION_SEED if split == "val" else seed
        return SyntheticScenes(num_samples, height, width, seed=split_seed,
                               sample_keys=SAMPLE_KEYS if sample_keys is None else sample_keys,
                               **(scene_options or {}))
    if dataset not in DATASETS + ("sequences",):
        raise PWOC3DError(f"unknown dataset {dataset!r}; choose one of {DATASETS + ('sequences',)}")
    if data_root is None:
        raise PWOC3DError(f"dataset {dataset!r} needs its folder: pass data_root (--data-root)")
    if not os.path.isdir(data_root):
        raise FileNotFoundError(f"{dataset} data root not found: {data_root}")
    if dataset == "sequences":
        return _sequence_split(data_root, split)
    try:
        if dataset == "kitti":
            from pwoc3d_keras.data.kitti import KittiSceneFlow

            return KittiSceneFlow(data_root, split, ground_truth)
        if dataset == "flyingthings3d":
            from pwoc3d_keras.data.flyingthings3d import FlyingThings3D

            return FlyingThings3D(data_root, split)
        from pwoc3d_keras.data.spring import Spring

        return Spring(data_root, split)
    except FileNotFoundError:
        raise
    except ValueError as error:
        # The readers reject unknown splits with a plain ValueError.
        raise PWOC3DError(f"{dataset} at {data_root}: {error}") from error


def recipe_sources(recipe, data_root=None, seed=0):
    """(training sequence, validation sequence) of a `TrainingRecipe`.

    Synthetic training scenes render only what a training batch reads
    (`contract.TRAINING_KEYS`, the backward keys for a temporal flip, the
    occlusion masks for an occlusion loss; the images alone for the
    self-supervised loss); the held-out ones render everything, occlusion
    masks included, for the scores.
    """
    if recipe.dataset == "synthetic":
        num_train, num_val = recipe.synthetic_size
        height, width = recipe.frame_size
        keys = (TRAINING_KEYS + (BACKWARD_KEYS if recipe.temporal_flip else ())
                + ((GT_OCCLUSION,) if recipe.occlusion_loss_weight else ()))
        if recipe.loss == SELF_SUPERVISED_LOSS:
            keys = IMAGE_KEYS
        train = dataset_split("synthetic", "train", synthetic_shape=(num_train, height, width), seed=seed,
                              scene_options=dict(recipe.synthetic_train_scenes), sample_keys=keys)
        val = dataset_split("synthetic", "val", synthetic_shape=(num_val, height, width))
        return train, val
    return (
        dataset_split(recipe.dataset, recipe.train_split, data_root),
        dataset_split(recipe.dataset, recipe.val_split, data_root),
    )


def fit_crop_to_frames(recipe, source):
    """`recipe` with its crop cut to the frames of `source` (multiples of 64), for a folder of sequences.

    A user's frames may be smaller than the recipe's crop: they then train
    whole, cut to the largest multiples of 64 that fit. Sized by the first
    sample; other recipes are returned unchanged.
    """
    if recipe.dataset != "sequences" or recipe.crop_size is None:
        return recipe
    height, width = source[0][IMAGE_KEYS[0]].shape[:2]
    crop = tuple(min(side, frame // SIZE_MULTIPLE * SIZE_MULTIPLE) for side, frame in zip(recipe.crop_size, (height, width)))
    if min(crop) < SIZE_MULTIPLE:
        raise PWOC3DError(f"{source.names[0]}: frames of {height}x{width}; training needs at least "
                          f"{SIZE_MULTIPLE}x{SIZE_MULTIPLE}")
    return dataclasses.replace(recipe, crop_size=crop)
