"""Tests of `pwoc3d_keras.training.augmentation` against NumPy re-computations."""

import cv2
import numpy as np
import pytest
import tensorflow as tf

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.training import augmentation as aug

HEIGHT, WIDTH = 130, 70


def seed(value):
    return tf.constant([value, 7], tf.int64)


def coordinate_image(height, width, offset=0.0):
    """(height, width, 3): channel 0 = x, channel 1 = y, channel 2 = offset; exact in float32."""
    y, x = np.mgrid[:height, :width].astype(np.float32)
    return np.stack([x, y, np.full_like(x, offset)], axis=-1)


def coordinate_sample(height=HEIGHT, width=WIDTH):
    """A sample whose every map encodes its own pixel coordinates, tagged per key."""
    sample = {key: coordinate_image(height, width, index) for index, key in enumerate(IMAGE_KEYS)}
    y, x = np.mgrid[:height, :width].astype(np.float32)
    sample["scene_flow"] = np.stack([x, y, x + 1000, y + 1000], axis=-1)
    sample["valid"] = np.stack([x, y, x + 2000, y + 2000], axis=-1)
    sample["scene_flow_backward"] = np.stack([x, y, x + 3000, y + 3000], axis=-1)
    sample["valid_backward"] = np.stack([x, y, x + 4000, y + 4000], axis=-1)
    sample["object_map"] = x + 10 * y + 1
    sample["occlusion"] = coordinate_image(height, width, 5.0)
    return sample


def numpy(sample):
    return {key: np.asarray(value) for key, value in sample.items()}


def test_parameters_stay_in_their_ranges():
    draws = [aug.draw_photometric_parameters(seed(i)) for i in range(200)]
    stacked = {key: np.stack([draw[key] for draw in draws]) for key in draws[0]}
    assert stacked["colour"].shape == (200, 3)
    for key, (low, high) in {
        "noise_sigma": (0.0, 0.04),
        "contrast": (0.2, 1.4),
        "colour": (0.5, 2.0),
        "gamma": (0.7, 1.5),
        "brightness": (-0.4, 0.4),
    }.items():
        assert stacked[key].min() >= low and stacked[key].max() <= high, key
        # A draw that collapsed to a constant would also pass the bounds.
        assert stacked[key].max() - stacked[key].min() > 0.5 * (high - low), key
    assert stacked["colour"][:, 0].tolist() != stacked["colour"][:, 1].tolist()


def test_one_draw_is_shared_by_the_four_images():
    image = np.random.default_rng(0).uniform(size=(1, 16, 12, 3)).astype(np.float32)
    images = tf.constant(np.repeat(image, 4, axis=0))
    parameters = aug.draw_photometric_parameters(seed(1))
    without_noise = {**parameters, "noise_sigma": tf.constant(0.0)}
    out = aug.apply_photometric_parameters(images, without_noise, seed(2)).numpy()
    for index in range(1, 4):
        np.testing.assert_array_equal(out[index], out[0])
    with_noise = aug.photometric_augmentation(images, seed(3)).numpy()
    assert not np.array_equal(with_noise[1], with_noise[0])


def test_photometric_transform_matches_numpy():
    rng = np.random.default_rng(1)
    images = rng.uniform(size=(4, 8, 6, 3)).astype(np.float32)
    parameters = {
        "noise_sigma": tf.constant(0.0),
        "contrast": tf.constant(0.6),
        "colour": tf.constant([0.5, 1.0, 1.8]),
        "gamma": tf.constant(1.3),
        "brightness": tf.constant(-0.1),
    }
    out = aug.apply_photometric_parameters(tf.constant(images), parameters, seed(0)).numpy()
    expected = np.empty_like(images)
    for index, image in enumerate(images.astype(np.float64)):
        mean = image.reshape(-1, 3).mean(axis=0)
        x = np.clip(((image - mean) * 0.6 + mean) * [0.5, 1.0, 1.8], 0, 1)
        expected[index] = np.clip(x**1.3 - 0.1, 0, 1)
    np.testing.assert_allclose(out, expected, atol=1e-5)
    contrast_only = {**parameters, "colour": tf.ones(3), "gamma": tf.constant(1.0), "brightness": tf.constant(0.0)}
    reference = tf.clip_by_value(tf.image.adjust_contrast(tf.constant(images), 0.6), 0, 1)
    np.testing.assert_allclose(
        aug.apply_photometric_parameters(tf.constant(images), contrast_only, seed(0)).numpy(), reference, atol=1e-5
    )


def test_photometric_augmentation_is_reproducible_and_seed_dependent():
    images = tf.random.stateless_uniform((4, 8, 8, 3), seed(0))
    first = aug.photometric_augmentation(images, seed(5)).numpy()
    np.testing.assert_array_equal(first, aug.photometric_augmentation(images, seed(5)).numpy())
    assert not np.array_equal(first, aug.photometric_augmentation(images, seed(6)).numpy())
    assert first.min() >= 0.0 and first.max() <= 1.0


def test_crop_takes_the_same_window_from_every_map():
    sample = coordinate_sample()
    windows = set()
    for value in range(6):
        out = numpy(aug.random_crop(sample, (128, 64), seed(value)))
        assert out.keys() == sample.keys()
        y0, x0 = int(out["left_t0"][0, 0, 1]), int(out["left_t0"][0, 0, 0])
        windows.add((y0, x0))
        for key, value_ in sample.items():
            np.testing.assert_array_equal(out[key], value_[y0 : y0 + 128, x0 : x0 + 64], err_msg=key)
    assert len(windows) > 1


def test_crop_size_is_validated():
    sample = coordinate_sample()
    with pytest.raises(ValueError, match="width 60 is not a positive multiple of 64"):
        aug.random_crop(sample, (128, 60), seed(0))
    with pytest.raises(ValueError, match=r"\(192, 64\) exceeds .* \(130, 70\)"):
        aug.random_crop(sample, (192, 64), seed(0))


def test_crop_too_large_for_a_dynamic_shape_fails_at_run_time():
    @tf.function(input_signature=[tf.TensorSpec((None, None, 3), tf.float32)])
    def crop(image):
        return aug.random_crop({"left_t0": image}, (192, 64), seed(0))["left_t0"]

    with pytest.raises(tf.errors.InvalidArgumentError, match=r"crop_size \(192, 64\) exceeds"):
        crop(tf.zeros((130, 70, 3)))


def test_vertical_flip_keeps_flow_pointing_at_the_matching_point():
    height, width = 5, 4
    rng = np.random.default_rng(2)
    sample = {key: coordinate_image(height, width) for key in IMAGE_KEYS}
    y, _ = np.mgrid[:height, :width]
    # Integer flows that stay inside the image, so the target pixel can be read back.
    v = np.where(y < height - 1, rng.integers(0, 2, size=y.shape), -1).astype(np.float32)
    u = np.zeros_like(v)
    sample["scene_flow"] = np.stack([u, v, rng.uniform(size=v.shape), rng.uniform(size=v.shape)], -1).astype(np.float32)
    sample["scene_flow_backward"] = -sample["scene_flow"]
    sample["object_map"] = rng.uniform(size=v.shape).astype(np.float32)
    out = numpy(aug.vertical_flip(sample))
    for row in range(height):
        for column in range(width):
            source_x, source_y = out["left_t0"][row, column, :2].astype(int)
            flow = out["scene_flow"][row, column]
            target = out["left_t1"][row + int(flow[1]), column + int(flow[0]), :2]
            original = sample["scene_flow"][source_y, source_x]
            np.testing.assert_array_equal(target, [source_x + original[0], source_y + original[1]])
            np.testing.assert_array_equal(flow[2:], original[2:])
    np.testing.assert_array_equal(out["scene_flow_backward"], -out["scene_flow"])
    np.testing.assert_array_equal(out["object_map"], sample["object_map"][::-1])
    np.testing.assert_array_equal(out["right_t0"], sample["right_t0"][::-1])


def test_temporal_flip_swaps_time_and_clears_left_t0_maps():
    sample = coordinate_sample(8, 6)
    out = numpy(aug.temporal_flip(sample))
    assert out.keys() == sample.keys()
    swapped = [
        ("left_t0", "left_t1"),
        ("right_t0", "right_t1"),
        ("scene_flow", "scene_flow_backward"),
        ("valid", "valid_backward"),
    ]
    for a, b in swapped:
        np.testing.assert_array_equal(out[a], sample[b])
        np.testing.assert_array_equal(out[b], sample[a])
    np.testing.assert_array_equal(out["object_map"], np.zeros((8, 6), np.float32))
    np.testing.assert_array_equal(out["occlusion"], np.zeros((8, 6, 3), np.float32))


def _remap(image, x, y):
    return cv2.remap(image, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def _warp_errors(sample):
    """Per-pixel mean abs error of right t, left t+1, right t+1 warped onto left t by the
    sample's target, with the network's warps: (x - d0, y), (x + u, y + v), (x + u - d1, y + v)."""
    height, width = sample["left_t0"].shape[:2]
    y, x = np.mgrid[:height, :width].astype(np.float64)
    u, v, d0, d1 = np.moveaxis(sample["scene_flow"], -1, 0)
    warped = [
        _remap(sample["right_t0"], x - d0, y),
        _remap(sample["left_t1"], x + u, y + v),
        _remap(sample["right_t1"], x + u - d1, y + v),
    ]
    return [np.abs(image - sample["left_t0"]).mean(axis=-1) for image in warped]


def test_temporal_flip_targets_warp_the_reversed_images_onto_left_t0():
    """On rendered scenes, the flipped sample's target warps as well as the forward one.

    The forward targets are checked against the images in tests/data; the
    renderer has no anti-aliasing, so ~15 % of the pixels (edges, occlusions)
    miss by more than 0.03 either way.
    """
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    scenes = SyntheticScenes(2, 96, 160, seed=3, illumination_change=0.0)
    for index in range(len(scenes)):
        sample = scenes[index]
        forward = _warp_errors(sample)
        backward = _warp_errors(numpy(aug.temporal_flip(sample)))
        for before, after in zip(forward, backward):
            assert np.median(after) < 0.01
            assert np.mean(after < 0.03) > 0.8
            assert np.mean(after < 0.03) > np.mean(before < 0.03) - 0.03


def test_temporal_flip_needs_backward_ground_truth():
    sample = coordinate_sample(8, 6)
    del sample["valid_backward"]
    with pytest.raises(ValueError, match="valid_backward"):
        aug.augment_sample(sample, seed(0), temporal_flip_probability=0.5)


def test_augment_sample_flips_by_seeded_coin():
    sample = coordinate_sample(8, 6)
    outcomes = set()
    flips = dict(photometric=False, vertical_flip_probability=0.5, temporal_flip_probability=0.5)
    for value in range(12):
        out = numpy(aug.augment_sample(sample, seed(value), **flips))
        again = numpy(aug.augment_sample(sample, seed(value), **flips))
        for key in out:
            np.testing.assert_array_equal(out[key], again[key])
        temporal = out["left_t0"][0, 0, 2] == 2.0
        vertical = out["left_t0"][0, 0, 1] == 7.0
        expected = aug.temporal_flip(sample) if temporal else sample
        expected = numpy(aug.vertical_flip(expected) if vertical else expected)
        for key in out:
            np.testing.assert_array_equal(out[key], expected[key], err_msg=key)
        outcomes.add((bool(temporal), bool(vertical)))
    assert len(outcomes) == 4


def test_augment_sample_photometric_only_touches_images():
    sample = coordinate_sample(8, 6)
    sample.update({key: sample[key] / 10.0 for key in IMAGE_KEYS})
    out = numpy(aug.augment_sample(sample, seed(3)))
    for key in sample:
        if key in IMAGE_KEYS:
            assert not np.array_equal(out[key], sample[key]), key
        else:
            np.testing.assert_array_equal(out[key], sample[key], err_msg=key)
