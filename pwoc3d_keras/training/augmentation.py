"""Training augmentation of one sample, in plain `tf` ops for use inside `tf.data`.

The recipe is the authors': a photometric transform drawn once and applied to all four
images, and the two geometric transforms that keep the epipolar constraint (a vertical flip
and a temporal flip); random crops bring samples to one size for batching. Nothing here
uses Keras, because Keras ops inside `dataset.map` break on the JAX and PyTorch backends.

Randomness is stateless: every function takes a `seed`, an int32 or int64 tensor of shape
(2,), and the same seed always gives the same result, so training runs are reproducible.

A sample is a dict of float32 tensors keyed as in `contract.py`: the four images
(height, width, 3) and, optionally, ground-truth maps (height, width) or
(height, width, channels), all in the same pixel grid.
"""

import tensorflow as tf

from pwoc3d_keras.constants import SIZE_MULTIPLE
from pwoc3d_keras.contract import (
    BACKWARD_KEYS,
    FORWARD_KEYS,
    GT_SCENE_FLOW,
    GT_SCENE_FLOW_BACKWARD,
    IMAGE_KEYS,
    LEFT_T0_ONLY_KEYS,
)

FLOW_KEYS = (GT_SCENE_FLOW, GT_SCENE_FLOW_BACKWARD)

_NOISE_SIGMA_RANGE = (0.0, 0.04)
_CONTRAST_RANGE = (0.2, 1.4)
_COLOUR_RANGE = (0.5, 2.0)
_GAMMA_RANGE = (0.7, 1.5)
_BRIGHTNESS_SIGMA = 0.2


def draw_photometric_parameters(seed):
    """Draws one set of photometric parameters (shared by the four images).

    Args:
        seed: int tensor (2,).

    Returns:
        dict of float32 tensors:
        `noise_sigma` () ~ U[0, 0.04], `contrast` () ~ U[0.2, 1.4],
        `colour` (3,) ~ U[0.5, 2] per RGB channel, `gamma` () ~ U[0.7, 1.5],
        `brightness` () ~ normal(0, 0.2) truncated at two sigma.
    """
    seeds = tf.random.experimental.stateless_split(seed, num=5)

    def uniform(shape, index, bounds):
        return tf.random.stateless_uniform(shape, seeds[index], minval=bounds[0], maxval=bounds[1])

    return {
        "noise_sigma": uniform([], 0, _NOISE_SIGMA_RANGE),
        "contrast": uniform([], 1, _CONTRAST_RANGE),
        "colour": uniform([3], 2, _COLOUR_RANGE),
        "gamma": uniform([], 3, _GAMMA_RANGE),
        "brightness": tf.random.stateless_truncated_normal([], seeds[4], stddev=_BRIGHTNESS_SIGMA),
    }


def apply_photometric_parameters(images, parameters, noise_seed):
    """Applies one photometric draw to a stack of images.

    With n ~ N(0, noise_sigma^2) drawn per pixel and channel, and m the mean of each
    image's channel over its pixels (the `tf.image.adjust_contrast` convention):

        x1 = (x + n - m) * contrast + m          m = mean of (x + n)
        x2 = clip(x1 * colour, 0, 1)
        x3 = clip(x2 ** gamma + brightness, 0, 1)

    Args:
        images: float32 (images, height, width, 3) in [0, 1].
        parameters: dict as returned by `draw_photometric_parameters`.
        noise_seed: int tensor (2,) for the per-pixel noise.

    Returns:
        float32 (images, height, width, 3) in [0, 1].
    """
    noisy = images + tf.random.stateless_normal(tf.shape(images), noise_seed) * parameters["noise_sigma"]
    mean = tf.reduce_mean(noisy, axis=(-3, -2), keepdims=True)
    contrasted = (noisy - mean) * parameters["contrast"] + mean
    coloured = tf.clip_by_value(contrasted * parameters["colour"], 0.0, 1.0)
    return tf.clip_by_value(tf.pow(coloured, parameters["gamma"]) + parameters["brightness"], 0.0, 1.0)


def photometric_augmentation(images, seed):
    """The authors' photometric augmentation, one draw for all images.

    Args:
        images: float32 (4, height, width, 3) in [0, 1], the four images stacked.
        seed: int tensor (2,).

    Returns:
        float32 (4, height, width, 3) in [0, 1]; see `apply_photometric_parameters`.
    """
    parameter_seed, noise_seed = tf.unstack(tf.random.experimental.stateless_split(seed, num=2))
    return apply_photometric_parameters(images, draw_photometric_parameters(parameter_seed), noise_seed)


def _check_crop_size(crop_size):
    if len(crop_size) != 2:
        raise ValueError(f"crop_size {crop_size!r} must be (height, width)")
    for name, value in zip(("height", "width"), crop_size):
        if not isinstance(value, int) or value <= 0 or value % SIZE_MULTIPLE:
            raise ValueError(
                f"crop_size {tuple(crop_size)}: {name} {value!r} is not a positive multiple of {SIZE_MULTIPLE}"
            )


def random_crop(sample, crop_size, seed):
    """Crops the same random window out of every map of a sample.

    The window's top-left corner (y0, x0) is uniform over
    [0, height - crop_height] x [0, width - crop_width]; every value becomes
    value[y0 : y0 + crop_height, x0 : x0 + crop_width].

    Args:
        sample: dict of (height, width) or (height, width, channels) tensors.
        crop_size: (crop_height, crop_width), Python ints, multiples of 64 (the network's
            coarsest level is 1/64 of the input).
        seed: int tensor (2,).

    Returns:
        dict with the same keys of (crop_height, crop_width[, channels]) tensors.

    Raises:
        ValueError: crop_size is not two positive multiples of 64, or it exceeds a sample
            whose size is known statically. For a size known only at run time, the
            check fails with `tf.errors.InvalidArgumentError` naming both sizes.
    """
    _check_crop_size(crop_size)
    sample = {key: tf.convert_to_tensor(value) for key, value in sample.items()}
    crop = tf.constant(crop_size, tf.int32)
    reference = next(iter(sample.values()))
    static_size = reference.shape[:2]
    if static_size.is_fully_defined() and (static_size[0] < crop_size[0] or static_size[1] < crop_size[1]):
        raise ValueError(f"crop_size {tuple(crop_size)} exceeds the sample's (height, width) {tuple(static_size)}")
    size = tf.shape(reference)[:2]
    fits = tf.debugging.assert_greater_equal(
        size, crop, message=f"crop_size {tuple(crop_size)} exceeds the sample's (height, width)"
    )
    with tf.control_dependencies([fits]):
        y_seed, x_seed = tf.unstack(tf.random.experimental.stateless_split(seed, num=2))
        y0 = tf.random.stateless_uniform([], y_seed, minval=0, maxval=size[0] - crop[0] + 1, dtype=tf.int32)
        x0 = tf.random.stateless_uniform([], x_seed, minval=0, maxval=size[1] - crop[1] + 1, dtype=tf.int32)
    cropped = {}
    for key, value in sample.items():
        channels = value.shape.rank - 2
        cropped[key] = tf.slice(value, [y0, x0] + [0] * channels, list(crop_size) + [-1] * channels)
    return cropped


def vertical_flip(sample):
    """Flips every map upside down.

    Row y moves to row height - 1 - y in every image, so a flow that led from row y to
    row y + v now leads from height - 1 - y to height - 1 - y - v: v is negated in
    `scene_flow` and `scene_flow_backward`; u and the disparities are unchanged.

    Args:
        sample: dict of (height, width) or (height, width, channels) tensors.

    Returns:
        dict with the same keys and shapes.
    """
    flipped = {key: tf.reverse(value, axis=[0]) for key, value in sample.items()}
    for key in FLOW_KEYS:
        if key in flipped:
            flipped[key] = flipped[key] * tf.constant([1.0, -1.0, 1.0, 1.0])
    return flipped


def temporal_flip(sample):
    """Reverses time: (left_t1, right_t1, left_t0, right_t0) with the backward ground truth.

    The images at t0 and t1 swap, and so do `scene_flow` <-> `scene_flow_backward` and
    `valid` <-> `valid_backward`. `object_map` and `occlusion` describe left_t0's grid
    and are unknown in left_t1's; they are kept (a `tf.data` element keeps one structure
    whichever branch a random flip takes) but set to zeros: background, and
    "not visible". The training target reads `object_map` as foreground, so after this
    flip no pixel counts as foreground.

    Args:
        sample: dict of tensors with the four images and both `scene_flow_backward`
            and `valid_backward` whenever `scene_flow` and `valid` are present.

    Returns:
        dict with the same keys and shapes.
    """
    missing = [backward for forward, backward in zip(FORWARD_KEYS, BACKWARD_KEYS)
               if backward not in sample and forward in sample]
    if missing:
        raise ValueError(f"temporal_flip needs the backward ground truth; the sample lacks {missing}")
    left_t0, right_t0, left_t1, right_t1 = IMAGE_KEYS
    swaps = {left_t0: left_t1, right_t0: right_t1, **dict(zip(FORWARD_KEYS, BACKWARD_KEYS))}
    swaps.update({target: source for source, target in swaps.items()})
    flipped = {}
    for key, value in sample.items():
        if key in LEFT_T0_ONLY_KEYS:
            flipped[key] = tf.zeros_like(value)
        else:
            flipped[key] = sample[swaps.get(key, key)]
    return flipped


def _maybe(transform, sample, probability, seed):
    """Applies `transform` with the given probability, by a stateless coin flip."""
    if probability <= 0.0:
        return sample
    heads = tf.random.stateless_uniform([], seed) < probability
    return tf.cond(heads, lambda: transform(sample), lambda: sample)


def augment_sample(sample, seed, photometric=True, vertical_flip_probability=0.0, temporal_flip_probability=0.0):
    """Random augmentation of one sample: temporal flip, vertical flip, photometric.

    Each flip is applied with its probability by an independent coin flip; the
    photometric transform (one draw for the four images) always when `photometric`.

    Args:
        sample: dict of tensors, see the module docstring; must hold the four images.
        seed: int tensor (2,).
        photometric: whether to apply `photometric_augmentation`.
        vertical_flip_probability: probability of `vertical_flip`.
        temporal_flip_probability: probability of `temporal_flip`; when positive the
            sample must carry the backward ground truth (`temporal_flip` raises otherwise).

    Returns:
        dict with the same keys and shapes.
    """
    temporal_seed, vertical_seed, photometric_seed = tf.unstack(tf.random.experimental.stateless_split(seed, num=3))
    sample = _maybe(temporal_flip, sample, temporal_flip_probability, temporal_seed)
    sample = _maybe(vertical_flip, sample, vertical_flip_probability, vertical_seed)
    if photometric:
        images = photometric_augmentation(tf.stack([sample[key] for key in IMAGE_KEYS]), photometric_seed)
        sample = {**sample, **dict(zip(IMAGE_KEYS, tf.unstack(images)))}
    return sample
