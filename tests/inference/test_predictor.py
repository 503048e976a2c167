"""Tests of `pwoc3d_keras/inference/predictor.py`: batches equal one-by-one prediction."""

import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.inference import Predictor, predict_scene_flow, size_batches


def test_size_batches_groups_equal_sizes_in_order():
    sizes = [(64, 128), (64, 64), (64, 128), (64, 128), (64, 64)]
    assert size_batches(sizes, 2) == [[0, 2], [3], [1, 4]]
    assert size_batches(sizes, 1) == [[0], [2], [3], [1], [4]]
    with pytest.raises(PWOC3DError, match="batch_size"):
        size_batches(sizes, 0)


@pytest.fixture(scope="module")
def model():
    from small_networks import small_model

    return small_model("full")


def _samples(sizes):
    rng = np.random.default_rng(5)
    return [{key: rng.uniform(0, 1, size + (3,)).astype(np.float32) for key in IMAGE_KEYS} for size in sizes]


@pytest.mark.multibackend
def test_batched_prediction_equals_one_by_one(model):
    # 70x130 runs at 64x128 as the others do, so JAX compiles the network's
    # operations for one size only; the sizes still differ, as batches must.
    samples = _samples([(64, 128), (70, 130), (64, 128)])
    batched = Predictor(model, batch_size=2).predict(samples)
    for sample, result in zip(samples, batched):
        (single,) = predict_scene_flow(model, [sample])
        assert set(result) == {"scene_flow", "occlusion"}
        height, width = sample["left_t0"].shape[:2]
        assert result["scene_flow"].shape == (height, width, 4)
        assert result["occlusion"].shape == (16, 32, 3)  # level 2 of 64x128
        # Batched convolutions round differently, by about 1e-6 of the max; the
        # random network amplifies that at a few pixels (PyTorch, width 0.25:
        # 11 of 32,768 values by up to 1.3e-4 of the max).
        for key in ("scene_flow", "occlusion"):
            scale = np.abs(single[key]).max()
            difference = np.abs(result[key] - single[key])
            assert np.mean(difference > 1e-5 * scale) <= 1e-3, key
            assert difference.max() <= 1e-3 * scale, key
    # Different inputs give different flow, so the order of the results is checked, too.
    assert not np.allclose(batched[0]["scene_flow"], batched[2]["scene_flow"])


@pytest.mark.multibackend
def test_bad_samples_name_the_key_and_shape(model):
    good = _samples([(64, 64)])[0]
    with pytest.raises(PWOC3DError, match=r"sample 0: missing images \['right_t1'\]"):
        Predictor(model).predict([{key: good[key] for key in IMAGE_KEYS[:3]}])
    with pytest.raises(PWOC3DError, match=r"right_t0 is \(64, 80, 3\)"):
        Predictor(model).predict([{**good, "right_t0": np.zeros((64, 80, 3), np.float32)}])
    with pytest.raises(PWOC3DError, match="one size"):
        Predictor(model, 2).predict_batch(_samples([(64, 64), (64, 128)]))
