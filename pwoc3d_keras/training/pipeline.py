"""The `tf.data` input pipeline: a dataset sequence to batches in the model's format.

Stages: sample indices -> seeded shuffle -> parallel loading of `source[i]` through
`tf.numpy_function` -> optional random crop -> optional augmentation -> batch -> model
format -> prefetch. Everything inside the pipeline is plain `tf`, so the datasets it makes
feed `model.fit` under the TensorFlow, JAX and PyTorch backends alike.

Model format: inputs are a dict {key: (batch, height, width, 3)} over `IMAGE_KEYS`;
targets a dict {key: target} over `output_keys`, where `target` is the one
(batch, height, width, 9) training target of `contract.pack_target`, shared by every key
but the occlusion output's: where the source has true occlusion masks
(`GT_OCCLUSION`, the synthetic scenes), that output's target is them,
(batch, height, width, 3), for `losses.OcclusionLoss`.
A source without ground truth (a test split) yields the inputs dict alone.
"""

import numpy as np
import tensorflow as tf

from pwoc3d_keras.contract import (
    BACKWARD_KEYS,
    GT_OBJECT_MAP,
    GT_OCCLUSION,
    GT_SCENE_FLOW,
    GT_VALID,
    IMAGE_KEYS,
    MULTISCALE_KEYS,
    PRED_OCCLUSION,
    PRED_SCENE_FLOW,
    SAMPLE_SHAPES,
    TRAINING_KEYS,
    check_sample_keys,
    pack_target,
)
from pwoc3d_keras.training.augmentation import augment_sample, random_crop

# The recipe's flip probability (FlyingThings3D) when a flip is switched on.
FLIP_PROBABILITY = 0.5



def _loader(source, keys, cache):
    """A NumPy function: index -> the sample's values in `keys` order, as float32.

    With `cache`, each sample is read once and kept in memory, keyed by index, so
    that caching does not freeze the shuffled order as `Dataset.cache` after the
    shuffle would.
    """
    memory = {}

    def load(index):
        index = int(index)
        if index in memory:
            return memory[index]
        sample = source[index]
        missing = [key for key in keys if key not in sample]
        if missing:
            raise KeyError(f"sample {index} ({source.names[index]!r}) lacks {missing} of source.sample_keys")
        values = [np.asarray(sample[key], dtype=np.float32) for key in keys]
        for key, value in zip(keys, values):
            expected = SAMPLE_SHAPES[key]
            if value.ndim != len(expected) or value.shape[2:] != expected[2:]:
                raise ValueError(
                    f"sample {index} ({source.names[index]!r}): {key} has shape {value.shape}, expected {expected}"
                )
        if cache:
            memory[index] = values
        return values

    return load


def _to_model_format(batch, output_keys):
    inputs = {key: batch[key] for key in IMAGE_KEYS}
    if GT_SCENE_FLOW not in batch:
        return inputs
    target = pack_target(batch[GT_SCENE_FLOW], batch[GT_VALID], batch.get(GT_OBJECT_MAP))
    targets = {key: target for key in output_keys}
    if PRED_OCCLUSION in targets and GT_OCCLUSION in batch:
        targets[PRED_OCCLUSION] = batch[GT_OCCLUSION]
    return inputs, targets


def make_dataset(
    source,
    batch_size=1,
    crop_size=None,
    augment=False,
    vertical_flip=False,
    temporal_flip=False,
    shuffle=False,
    repeat=False,
    seed=0,
    num_parallel_calls=tf.data.AUTOTUNE,
    output_keys=(PRED_SCENE_FLOW,) + MULTISCALE_KEYS,
    prefetch=tf.data.AUTOTUNE,
    cache=False,
    drop_remainder=None,
):
    """Builds the training or evaluation `tf.data.Dataset` of a dataset sequence.

    Args:
        source: a dataset sequence (`len`, `source[i]` -> dict of float32 arrays,
            `names`, `sample_keys`); read from several threads when
            `num_parallel_calls` > 1.
        batch_size: samples per batch. Samples of different sizes batch only after a
            crop: without `crop_size`, batching them fails at run time with
            `tf.errors.InvalidArgumentError`.
        crop_size: None, or (height, width) multiples of 64 for `random_crop`.
        augment: apply the photometric augmentation.
        vertical_flip: flip upside down with probability 0.5.
        temporal_flip: reverse time with probability 0.5; a no-op unless the source
            carries `scene_flow_backward` and `valid_backward`.
        shuffle: visit the samples in a seeded random order, a new one each pass.
        repeat: repeat forever; the last, incomplete batch of a pass is then dropped.
        seed: base seed of the shuffle, crops and augmentation. The same seed gives
            the same batches; each pass over the data (each `repeat` or each new
            iteration of the dataset) draws fresh crops and augmentation.
        num_parallel_calls: parallelism of loading and augmentation.
        output_keys: the model outputs that receive the target.
        prefetch: batches to prefetch, `tf.data.AUTOTUNE`, or None for none.
        cache: keep every loaded sample in memory (before crop and augmentation).
        drop_remainder: leave out a last batch of fewer than `batch_size`
            samples; None: when repeating.

    Returns:
        A `tf.data.Dataset` of (inputs, targets), or of inputs alone when the source
        has no ground truth (see the module docstring).
    """
    keys = tuple(source.sample_keys)
    check_sample_keys(keys)
    has_backward = all(key in keys for key in BACKWARD_KEYS)
    vertical_probability = FLIP_PROBABILITY if vertical_flip else 0.0
    temporal_probability = FLIP_PROBABILITY if temporal_flip and has_backward else 0.0
    randomised = augment or vertical_probability > 0.0 or temporal_probability > 0.0

    indices = tf.data.Dataset.range(len(source))
    if shuffle:
        indices = indices.shuffle(len(source), seed=seed, reshuffle_each_iteration=True)
    # One random int64 per element, re-drawn on each pass, seeds that element's
    # crop and augmentation together with its index.
    draws = tf.data.Dataset.random(seed=seed, rerandomize_each_iteration=True)
    elements = tf.data.Dataset.zip(indices, draws)
    if repeat:
        elements = elements.repeat()

    load = _loader(source, keys, cache)

    def load_and_prepare(index, draw):
        values = tf.numpy_function(load, [index], [tf.float32] * len(keys))
        sample = {key: tf.ensure_shape(value, SAMPLE_SHAPES[key]) for key, value in zip(keys, values)}
        crop_seed, augment_seed = tf.unstack(tf.random.experimental.stateless_split(tf.stack([draw, index]), num=2))
        if crop_size is not None:
            sample = random_crop(sample, crop_size, crop_seed)
        if randomised:
            sample = augment_sample(sample, augment_seed, augment, vertical_probability, temporal_probability)
        return {key: value for key, value in sample.items() if key in TRAINING_KEYS + (GT_OCCLUSION,)}

    dataset = elements.map(load_and_prepare, num_parallel_calls=num_parallel_calls, deterministic=True)
    dataset = dataset.batch(batch_size, drop_remainder=repeat if drop_remainder is None else drop_remainder)
    dataset = dataset.map(lambda batch: _to_model_format(batch, output_keys))
    if prefetch is not None:
        dataset = dataset.prefetch(prefetch)
    return dataset
