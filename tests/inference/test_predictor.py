"""Tests of `pwoc3d_keras/inference/predictor.py`: batches equal one-by-one prediction."""

import keras
import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.inference import Predictor, predict_scene_flow, size_batches
from pwoc3d_keras.inference import predictor as predictor_module
from pwoc3d_keras.inference.predictor import EAGER_BATCHES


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
@pytest.mark.large_under("jax")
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
        _assert_equal_but_for_rounding(result, single)
    # Different inputs give different flow, so the order of the results is checked, too.
    assert not np.allclose(batched[0]["scene_flow"], batched[2]["scene_flow"])


def _assert_equal_but_for_rounding(result, expected):
    """Batched or compiled convolutions round differently, by about 1e-6 of the max; the
    random network amplifies that at a few pixels (PyTorch, width 0.25: 11 of 32,768
    values by up to 1.3e-4 of the max; XLA's fusions under JAX: 8 by up to 1.7e-4)."""
    for key in ("scene_flow", "occlusion"):
        scale = np.abs(expected[key]).max()
        difference = np.abs(result[key] - expected[key])
        assert np.mean(difference > 1e-5 * scale) <= 1e-3, key
        assert difference.max() <= 1e-3 * scale, key


def _eager_outputs(model, sample):
    """The model's outputs for one sample at the network's size, called eagerly, as NumPy without the batch axis."""
    outputs = model({key: sample[key][None] for key in IMAGE_KEYS}, training=False)
    return {key: keras.ops.convert_to_numpy(outputs[key])[0] for key in ("scene_flow", "occlusion")}


@pytest.mark.multibackend
@pytest.mark.large_under("jax")
def test_compiled_batches_give_the_eager_numbers_and_follow_the_weights(model, monkeypatch):
    """After a size's eager batches (`EAGER_BATCHES`) the compiled call runs: same outputs, current weights."""
    compiled_runs = []
    real_compiled_call = predictor_module._compiled_call

    def counted_compiled_call(model):
        call = real_compiled_call(model)

        def counted(inputs):
            compiled_runs.append(inputs)
            return call(inputs)

        return counted

    monkeypatch.setattr(predictor_module, "_compiled_call", counted_compiled_call)
    (sample,) = _samples([(64, 128)])
    predictor = Predictor(model)
    reference = _eager_outputs(model, sample)
    runs = 4
    results = [predictor.predict_batch([sample])[0] for _ in range(runs)]
    eager_batches = EAGER_BATCHES.get(keras.backend.backend())
    assert len(compiled_runs) == (0 if eager_batches is None else runs - eager_batches)
    for result in results:
        _assert_equal_but_for_rounding(result, reference)
    # A model trained between calls: the compiled call runs its new weights.
    kernel = model.get_layer("context_network").weights[0]
    saved = keras.ops.convert_to_numpy(kernel)
    try:
        kernel.assign(saved * 2.0)
        changed = predictor.predict_batch([sample])[0]
        expected = _eager_outputs(model, sample)
    finally:
        kernel.assign(saved)
    assert not np.allclose(changed["scene_flow"], reference["scene_flow"], atol=1e-3)
    _assert_equal_but_for_rounding(changed, expected)


@pytest.mark.multibackend
def test_bad_samples_name_the_key_and_shape(model):
    good = _samples([(64, 64)])[0]
    with pytest.raises(PWOC3DError, match=r"sample 0: missing images \['right_t1'\]"):
        Predictor(model).predict([{key: good[key] for key in IMAGE_KEYS[:3]}])
    with pytest.raises(PWOC3DError, match=r"right_t0 is \(64, 80, 3\)"):
        Predictor(model).predict([{**good, "right_t0": np.zeros((64, 80, 3), np.float32)}])
    with pytest.raises(PWOC3DError, match="one size"):
        Predictor(model, 2).predict_batch(_samples([(64, 64), (64, 128)]))


def _constant_flow_model():
    """A stand-in network whose scene flow is (1, 2, 3, 4) px everywhere, at the size it is given."""
    import keras

    inputs = {key: keras.Input((None, None, 3), name=key) for key in IMAGE_KEYS}
    ones = keras.ops.ones_like(inputs["left_t0"][..., :1])
    return keras.Model(inputs, {"scene_flow": keras.ops.concatenate([ones, 2 * ones, 3 * ones, 4 * ones], axis=-1)})


@pytest.mark.parametrize(
    "size, options, run_size",
    [
        ((100, 300), {"scale": 0.7}, (70, 210)),
        ((256, 512), {"max_pixels": 128 * 256}, (128, 256)),
        ((256, 512), {"max_pixels": 256 * 512}, (256, 512)),
        ((256, 512), {"scale": 0.25, "max_pixels": 128 * 256}, (64, 128)),
    ],
)
def test_a_smaller_run_size_gives_scene_flow_in_pixels_of_the_input(size, options, run_size):
    predictor = Predictor(_constant_flow_model(), **options)
    assert predictor.network_input_size(*size) == run_size
    (result,) = predictor.predict(_samples([size]))
    assert result["scene_flow"].shape == size + (4,)
    # Motion measured in the smaller grid, in pixels of the input's: u, d0, d1 by the width ratio, v by the height's.
    sx, sy = size[1] / run_size[1], size[0] / run_size[0]
    np.testing.assert_allclose(result["scene_flow"], np.broadcast_to([sx, 2 * sy, 3 * sx, 4 * sx], size + (4,)),
                               rtol=1e-6)


def test_bad_scales_and_sizes_too_small_to_run_are_refused():
    model = _constant_flow_model()
    for options in ({"scale": 0}, {"scale": 1.5}, {"scale": float("nan")}, {"max_pixels": 100}):
        with pytest.raises(PWOC3DError, match=next(iter(options))):
            Predictor(model, **options)
    with pytest.raises(PWOC3DError, match="100x200 frame scaled to 50x100 is under the network's 64x64"):
        Predictor(model, scale=0.5).predict(_samples([(100, 200)]))


def test_a_frame_that_would_not_fit_is_refused_with_a_scale_that_fits(model, monkeypatch):
    from pwoc3d_keras.inference import MemoryNeedError, memory

    available = memory.needed_bytes(model, 1024, 2048, 1, memory.resident_bytes()) - 1
    monkeypatch.setattr(memory, "available_bytes", lambda: available)
    Predictor(model).ensure_memory(1024, 1024, 1)
    with pytest.raises(MemoryNeedError, match=r"a frame of 2048x4096 would need about [\d.]+ GiB more memory; "
                                              r"[\d.]+ GiB is available; run it at a smaller size: scale 0.\d+") as error:
        Predictor(model).ensure_memory(2048, 4096, 1)
    scale = error.value.scale
    assert error.value.need > error.value.available == available
    Predictor(model, scale=scale).ensure_memory(2048, 4096, 1)
    with pytest.raises(MemoryNeedError):
        Predictor(model, scale=scale + 0.01).ensure_memory(2048, 4096, 1)
    with pytest.raises(MemoryNeedError, match="2 frames of 1024x2048 .*, or with a smaller batch"):
        Predictor(model, batch_size=2).ensure_memory(1024, 2048, 2)
    # Checked before the network runs: nothing fits in no memory at all.
    monkeypatch.setattr(memory, "available_bytes", lambda: 0)
    with pytest.raises(MemoryNeedError, match="no scale down to the network's 64x64 minimum fits"):
        Predictor(model).predict(_samples([(64, 64)]))
    assert Predictor(model, check_memory=False).predict(_samples([(64, 64)]))[0]["scene_flow"].shape == (64, 64, 4)
