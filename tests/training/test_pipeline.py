"""Tests of `pwoc3d_keras.training.pipeline` on tiny in-test dataset sequences."""

import numpy as np
import pytest
import tensorflow as tf

from pwoc3d_keras.contract import IMAGE_KEYS, MULTISCALE_KEYS, TARGET_CHANNELS
from pwoc3d_keras.training.pipeline import make_dataset


class ListSource:
    """A dataset sequence over a list of sample dicts."""

    def __init__(self, samples):
        self.samples = samples
        self.names = [f"sample_{index}" for index in range(len(samples))]
        self.sample_keys = tuple(samples[0])

    def __len__(self):
        return len(self.samples)

    def __getitem__(self, index):
        return self.samples[index]


def make_sample(index, height, width, keys):
    """Images and ground truth encode (x, y) and the sample index, so crops and order can be read back."""
    y, x = np.mgrid[:height, :width].astype(np.float32)
    tag = np.full_like(x, index)
    coordinates = np.stack([x, y, tag], axis=-1)
    maps = {
        **{key: coordinates / 1000.0 for key in IMAGE_KEYS},
        "scene_flow": np.stack([x, y, tag, tag + 1], axis=-1),
        "valid": np.stack([x, y, tag, np.ones_like(x)], axis=-1),
        "scene_flow_backward": np.stack([x, y, -tag, tag], axis=-1),
        "valid_backward": np.ones((height, width, 4), np.float32),
        "object_map": (x + y) % 2,
        "occlusion": np.ones((height, width, 3), np.float32),
    }
    return {key: maps[key] for key in keys}


def source_of(count, keys, sizes=((8, 6),)):
    return ListSource([make_sample(i, *sizes[i % len(sizes)], keys) for i in range(count)])


TRAIN_KEYS = IMAGE_KEYS + ("scene_flow", "valid", "object_map")


def indices_of(dataset):
    return [int(v) for inputs, _ in dataset for v in np.asarray(inputs["left_t0"])[:, 0, 0, 2] * 1000.0 + 0.5]


def test_batches_have_the_model_format():
    source = source_of(3, TRAIN_KEYS)
    batches = list(make_dataset(source, batch_size=2))
    assert [np.asarray(inputs["left_t0"]).shape[0] for inputs, _ in batches] == [2, 1]
    inputs, targets = batches[0]
    assert set(inputs) == set(IMAGE_KEYS)
    for key in IMAGE_KEYS:
        assert inputs[key].shape == (2, 8, 6, 3) and inputs[key].dtype == tf.float32
        np.testing.assert_array_equal(inputs[key][1], source[1][key])
    assert tuple(targets) == ("scene_flow",) + MULTISCALE_KEYS
    expected = np.stack(
        [np.concatenate([s["scene_flow"], s["valid"], s["object_map"][..., None]], -1) for s in source.samples[:2]]
    )
    for target in targets.values():
        assert target.shape == (2, 8, 6, TARGET_CHANNELS) and target.dtype == tf.float32
        np.testing.assert_array_equal(target, expected)


def test_foreground_is_zero_without_object_map_and_extra_keys_are_dropped():
    keys = IMAGE_KEYS + ("scene_flow", "valid", "scene_flow_backward", "valid_backward", "occlusion")
    inputs, targets = next(iter(make_dataset(source_of(1, keys), output_keys=("scene_flow",))))
    assert set(targets) == {"scene_flow"}
    np.testing.assert_array_equal(targets["scene_flow"][..., 8], np.zeros((1, 8, 6)))
    assert set(inputs) == set(IMAGE_KEYS)


def test_the_occlusion_output_gets_the_true_masks_where_the_source_has_them():
    keys = TRAIN_KEYS + ("occlusion",)
    source = source_of(2, keys)
    source.samples[1]["occlusion"][:, :3, 1] = 0.0
    _, targets = next(iter(make_dataset(source, batch_size=2, output_keys=("scene_flow", "occlusion"))))
    assert targets["scene_flow"].shape == (2, 8, 6, TARGET_CHANNELS)
    np.testing.assert_array_equal(targets["occlusion"], np.stack([s["occlusion"] for s in source.samples]))
    # Without true masks the occlusion output keeps the shared target, which no loss reads.
    _, targets = next(iter(make_dataset(source_of(1, TRAIN_KEYS), output_keys=("scene_flow", "occlusion"))))
    np.testing.assert_array_equal(targets["occlusion"], targets["scene_flow"])


def test_test_split_yields_inputs_only():
    dataset = make_dataset(source_of(2, IMAGE_KEYS), augment=True, vertical_flip=True, temporal_flip=True)
    assert set(dataset.element_spec) == set(IMAGE_KEYS)
    assert [inputs["left_t0"].shape for inputs in dataset] == [(1, 8, 6, 3)] * 2


def test_shuffle_is_seeded_and_changes_each_pass():
    source = source_of(8, TRAIN_KEYS)
    dataset = make_dataset(source, shuffle=True, seed=3)
    first, second = indices_of(dataset), indices_of(dataset)
    assert sorted(first) == list(range(8)) and sorted(second) == list(range(8))
    assert first != second
    assert indices_of(make_dataset(source, shuffle=True, seed=3)) == first
    assert indices_of(make_dataset(source, shuffle=True, seed=4)) != first
    assert indices_of(make_dataset(source)) == list(range(8))


def test_crops_mixed_sizes_to_one_window_for_inputs_and_targets():
    source = source_of(4, TRAIN_KEYS, sizes=((128, 70), (70, 200)))
    dataset = make_dataset(source, batch_size=2, crop_size=(64, 64), repeat=True)
    assert dataset.element_spec[0]["left_t0"].shape == (2, 64, 64, 3)
    for inputs, targets in dataset.take(3):
        target = np.asarray(targets["scene_flow"])
        for key in IMAGE_KEYS:
            # Images hold coordinates / 1000 (images live in [0, 1]): float32 round-off only.
            np.testing.assert_allclose(np.asarray(inputs[key])[..., :2] * 1000.0, target[..., :2], atol=1e-3)
        # A crop of a coordinate image is its top-left corner plus the grid.
        y, x = np.mgrid[:64, :64]
        for crop in target:
            np.testing.assert_array_equal(crop[..., 0] - crop[0, 0, 0], x)
            np.testing.assert_array_equal(crop[..., 1] - crop[0, 0, 1], y)


def test_augmentation_is_reproducible_and_fresh_each_pass():
    source = source_of(2, TRAIN_KEYS + ("scene_flow_backward", "valid_backward"), sizes=((70, 70),))

    def run(dataset):
        return [np.asarray(inputs["right_t1"]) for inputs, _ in dataset]

    options = dict(crop_size=(64, 64), augment=True, vertical_flip=True, temporal_flip=True, seed=5)
    dataset = make_dataset(source, **options)
    first = run(dataset)
    np.testing.assert_array_equal(first, run(make_dataset(source, **options)))
    assert not np.array_equal(first, run(dataset))
    assert not np.array_equal(first, run(make_dataset(source, **{**options, "seed": 6})))


def test_cache_reads_each_sample_once():
    class CountingSource(ListSource):
        reads = []

        def __getitem__(self, index):
            self.reads.append(index)
            return super().__getitem__(index)

    source = CountingSource([make_sample(i, 8, 6, TRAIN_KEYS) for i in range(2)])
    dataset = make_dataset(source, cache=True, shuffle=True)
    assert sorted(indices_of(dataset) + indices_of(dataset)) == [0, 0, 1, 1]
    assert sorted(source.reads) == [0, 1]


def test_unknown_or_missing_keys_are_named():
    with pytest.raises(ValueError, match="unknown keys \\['depth'\\]"):
        make_dataset(ListSource([{**make_sample(0, 8, 6, TRAIN_KEYS), "depth": np.zeros((8, 6))}]))
    with pytest.raises(ValueError, match="lacks \\['valid'\\]"):
        make_dataset(source_of(1, IMAGE_KEYS + ("scene_flow",)))


def test_a_sample_of_the_wrong_shape_is_named():
    source = source_of(1, TRAIN_KEYS)
    source.samples[0]["valid"] = source.samples[0]["valid"][..., :3]
    with pytest.raises(tf.errors.OpError, match=r"sample 0 \('sample_0'\): valid has shape \(8, 6, 3\)"):
        list(make_dataset(source))


@pytest.mark.multibackend
def test_model_fit_accepts_the_dataset():
    import keras

    inputs = {key: keras.Input((None, None, 3), name=key) for key in IMAGE_KEYS}
    features = keras.layers.Concatenate()([inputs[key] for key in IMAGE_KEYS])
    outputs = {"scene_flow": keras.layers.Conv2D(TARGET_CHANNELS, 1, name="scene_flow")(features)}
    model = keras.Model(inputs, outputs)
    model.compile(optimizer="sgd", loss={"scene_flow": "mse"})
    dataset = make_dataset(
        source_of(3, TRAIN_KEYS, sizes=((64, 70),)), batch_size=2, crop_size=(64, 64), augment=True,
        shuffle=True, repeat=True, output_keys=("scene_flow",),
    )
    history = model.fit(dataset, steps_per_epoch=2, epochs=1, shuffle=False, verbose=0)
    assert np.isfinite(float(history.history["loss"][0]))
    batch = next(dataset.as_numpy_iterator())
    assert isinstance(batch[0]["left_t0"], np.ndarray) and isinstance(batch[1]["scene_flow"], np.ndarray)
