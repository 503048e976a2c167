"""Tests of `pwoc3d_keras.training.losses` against NumPy loops written here."""

import cv2
import keras
import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.contract import MULTISCALE_KEYS, PRED_SCENE_FLOW
from pwoc3d_keras.training.losses import FineTuningLoss, MultiScaleLevelLoss, OcclusionLoss, multiscale_loss

pytestmark = pytest.mark.multibackend

GT_SIZE = (32, 48)
# Downsampling by 4, 8, 16 and 32 (as the pyramid does), a non-integer factor,
# the identity and an upsampling.
LEVEL_SIZES = ((8, 12), (4, 6), (2, 3), (1, 2), (5, 7), GT_SIZE, (40, 60))


def _targets(rng, batch=2, size=GT_SIZE, valid_fraction=1.0):
    flow = rng.normal(scale=10.0, size=(batch, *size, 4))
    valid = (rng.random((batch, *size, 4)) < valid_fraction).astype(np.float64)
    valid[..., 1] = valid[..., 0]
    foreground = (rng.random((batch, *size, 1)) < 0.3).astype(np.float64)
    return np.concatenate([flow, valid, foreground], axis=-1).astype(np.float32)


def _resize(image, size):
    # For float32 input cv2's INTER_LINEAR uses half-pixel centres without
    # antialiasing, like tf.image.resize; test_cv2_reference_matches_tf pins it.
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)


def _level_loss_reference(y_true, estimate, pixel_reduction):
    per_sample = []
    for b in range(y_true.shape[0]):
        gt = _resize(y_true[b, ..., 0:4], estimate.shape[1:3]) / 20.0
        total = 0.0
        for i in range(estimate.shape[1]):
            for j in range(estimate.shape[2]):
                total += np.sqrt(np.sum((gt[i, j] - estimate[b, i, j]) ** 2))
        pixels = estimate.shape[1] * estimate.shape[2]
        per_sample.append(total / pixels if pixel_reduction == "mean" else total)
    return np.array(per_sample)


def _fine_tuning_reference(y_true, prediction):
    per_sample = []
    for b in range(y_true.shape[0]):
        pred = _resize(prediction[b], y_true.shape[1:3])
        values = []
        for i in range(y_true.shape[1]):
            for j in range(y_true.shape[2]):
                if np.all(y_true[b, i, j, 4:8] == 1):
                    absolute = np.sum(np.abs(y_true[b, i, j, 0:4] - pred[i, j])) / 20.0
                    values.append((absolute + 0.01) ** 0.4)
        per_sample.append(np.mean(values) if values else 0.0)
    return np.array(per_sample)


def _per_sample(loss, y_true, y_pred):
    """The (batch,) values of `loss` before Keras' batch reduction."""
    return ops.convert_to_numpy(loss.call(ops.convert_to_tensor(y_true), ops.convert_to_tensor(y_pred)))


def test_cv2_reference_matches_tf():
    import tensorflow as tf

    image = np.random.default_rng(0).normal(size=(*GT_SIZE, 4)).astype(np.float32)
    for size in LEVEL_SIZES:
        expected = tf.image.resize(image[None], size, method="bilinear", antialias=False).numpy()[0]
        np.testing.assert_allclose(_resize(image, size), expected, atol=1e-5)


@pytest.mark.parametrize("pixel_reduction", ["mean", "sum"])
@pytest.mark.parametrize("size", LEVEL_SIZES)
def test_level_loss_matches_numpy(size, pixel_reduction):
    rng = np.random.default_rng(1)
    y_true = _targets(rng)
    estimate = rng.normal(scale=0.5, size=(2, *size, 4)).astype(np.float32)
    loss = MultiScaleLevelLoss(pixel_reduction)
    per_sample = _per_sample(loss, y_true, estimate)
    expected = _level_loss_reference(y_true, estimate, pixel_reduction)
    np.testing.assert_allclose(per_sample, expected, rtol=1e-5)
    np.testing.assert_allclose(float(loss(y_true, estimate)), expected.mean(), rtol=1e-5)


def test_level_loss_ignores_validity():
    rng = np.random.default_rng(2)
    y_true = _targets(rng)
    sparse = y_true.copy()
    sparse[..., 4:8] = 0.0
    estimate = rng.normal(size=(2, 8, 12, 4)).astype(np.float32)
    loss = MultiScaleLevelLoss()
    assert float(loss(y_true, estimate)) == pytest.approx(float(loss(sparse, estimate)))


@pytest.mark.parametrize("pred_size", [GT_SIZE, (16, 24)])
def test_fine_tuning_loss_matches_numpy(pred_size):
    rng = np.random.default_rng(3)
    y_true = _targets(rng, valid_fraction=0.8)
    prediction = rng.normal(scale=10.0, size=(2, *pred_size, 4)).astype(np.float32)
    per_sample = _per_sample(FineTuningLoss(), y_true, prediction)
    np.testing.assert_allclose(per_sample, _fine_tuning_reference(y_true, prediction), rtol=1e-5)


def test_fine_tuning_loss_sample_without_valid_pixel_is_zero():
    rng = np.random.default_rng(4)
    y_true = _targets(rng)
    y_true[1, ..., 4:8] = 0.0
    y_true[0, :, :, 7] = 0.0
    y_true[0, 0, 0, 4:8] = 1.0
    prediction = np.zeros((2, *GT_SIZE, 4), np.float32)
    per_sample = _per_sample(FineTuningLoss(), y_true, prediction)
    expected_first = (np.sum(np.abs(y_true[0, 0, 0, 0:4])) / 20.0 + 0.01) ** 0.4
    np.testing.assert_allclose(per_sample, [expected_first, 0.0], rtol=1e-5)


def _gradient(loss, y_true, y_pred):
    """d loss / d y_pred on the active backend."""
    backend = keras.backend.backend()
    if backend == "tensorflow":
        import tensorflow as tf

        variable = tf.Variable(y_pred)
        with tf.GradientTape() as tape:
            value = loss(y_true, variable)
        return tape.gradient(value, variable).numpy()
    if backend == "jax":
        import jax

        return np.asarray(jax.grad(lambda p: loss(y_true, p))(y_pred))
    import torch

    tensor = torch.tensor(y_pred, requires_grad=True)
    loss(torch.tensor(y_true), tensor).backward()
    return tensor.grad.numpy()


@pytest.mark.parametrize("loss", [MultiScaleLevelLoss(), FineTuningLoss()], ids=["level", "fine_tuning"])
def test_gradients_are_finite_even_at_exact_pixels(loss):
    rng = np.random.default_rng(5)
    y_true = _targets(rng, size=(8, 12), valid_fraction=0.5)
    y_pred = rng.normal(size=(2, 8, 12, 4)).astype(np.float32)
    if isinstance(loss, MultiScaleLevelLoss):
        y_pred[0, 0, 0] = y_true[0, 0, 0, 0:4] / 20.0
    else:
        y_pred[0, 0, 0] = y_true[0, 0, 0, 0:4]
    gradient = _gradient(loss, y_true, y_pred)
    assert np.all(np.isfinite(gradient))
    assert np.any(gradient != 0)


@pytest.mark.parametrize(
    "loss",
    [MultiScaleLevelLoss("sum", name="level_3_loss"), FineTuningLoss(name="ft", reduction="sum")],
    ids=["level", "fine_tuning"],
)
def test_serialization_round_trip(loss):
    restored = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(loss))
    assert type(restored) is type(loss)
    assert restored.get_config() == loss.get_config()


def test_multiscale_loss_variants():
    losses, weights = multiscale_loss()
    assert tuple(losses) == tuple(weights) == MULTISCALE_KEYS
    assert tuple(weights.values()) == (1.0, 1.0, 1.0, 2.0, 4.0)
    assert {loss.pixel_reduction for loss in losses.values()} == {"mean"}
    losses, weights = multiscale_loss("paper")
    assert tuple(weights.values()) == (0.005, 0.01, 0.02, 0.08, 0.32)
    assert {loss.pixel_reduction for loss in losses.values()} == {"sum"}


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="'pwc'.*authors.*paper"):
        multiscale_loss("pwc")
    with pytest.raises(ValueError, match="'max'"):
        MultiScaleLevelLoss("max")
    with pytest.raises(ValueError, match=r"9 channels.*\(2, 8, 12, 4\)"):
        FineTuningLoss()(np.zeros((2, 8, 12, 4), np.float32), np.zeros((2, 8, 12, 4), np.float32))


def test_sizes_known_only_at_run_time():
    """KITTI frames differ in size: a TF training graph sees heights and widths of None."""
    if keras.backend.backend() != "tensorflow":
        pytest.skip("tracing with unknown sizes is a TensorFlow graph's concern")
    import tensorflow as tf

    rng = np.random.default_rng(3)
    target = np.concatenate([rng.normal(size=(1, 20, 30, 4)), np.ones((1, 20, 30, 5))], -1).astype("float32")
    estimate = rng.normal(size=(1, 5, 8, 4)).astype("float32")
    spec = [tf.TensorSpec((None, None, None, 9)), tf.TensorSpec((None, None, None, 4))]
    for loss in (FineTuningLoss(), MultiScaleLevelLoss()):
        traced = tf.function(loss.call, input_signature=spec)
        np.testing.assert_allclose(traced(target, estimate), loss.call(target, estimate), rtol=1e-6)


def _tiny_model():
    """Dict outputs named like the network's: levels at 1/4 ... 1/64 of (64, 64)."""
    images = keras.Input((64, 64, 3))
    features = keras.layers.Conv2D(4, 3, strides=4, padding="same", name="level_2")(images)
    upsampling = keras.layers.UpSampling2D(4, interpolation="bilinear", name=PRED_SCENE_FLOW)
    outputs = {"level_2": features, PRED_SCENE_FLOW: upsampling(features)}
    for level in (3, 4, 5, 6):
        features = keras.layers.Conv2D(4, 3, strides=2, padding="same", name=f"level_{level}")(features)
        outputs[f"level_{level}"] = features
    return keras.Model(images, outputs)


@pytest.mark.parametrize("variant", ["authors", "paper"])
def test_compile_and_fit_with_dict_losses(variant):
    keras.utils.set_random_seed(0)
    rng = np.random.default_rng(6)
    images = rng.random((2, 64, 64, 3)).astype(np.float32)
    y_true = _targets(rng, size=(64, 64))
    # "scene_flow" has a target but no loss: Keras 3 accepts and ignores it.
    targets = {key: y_true for key in (*MULTISCALE_KEYS, PRED_SCENE_FLOW)}
    model = _tiny_model()
    losses, weights = multiscale_loss(variant)
    model.compile(keras.optimizers.Adam(1e-3), loss=losses, loss_weights=weights)
    history = model.fit(images, targets, batch_size=2, epochs=2, verbose=0)
    assert np.all(np.isfinite(history.history["loss"]))

    outputs = model.predict(images, verbose=0)
    pixel_reduction = "mean" if variant == "authors" else "sum"
    expected = sum(
        weights[key] * _level_loss_reference(y_true, outputs[key], pixel_reduction).mean() for key in MULTISCALE_KEYS
    )
    evaluated = model.evaluate(images, targets, batch_size=2, verbose=0, return_dict=True)
    assert evaluated["loss"] == pytest.approx(expected, rel=1e-4)


def test_multiscale_loss_weights_can_be_replaced():
    _, weights = multiscale_loss("authors", weights=(0, 0, 0.5, 1, 4))
    assert list(weights.values()) == [0.0, 0.0, 0.5, 1.0, 4.0]
    _, authors = multiscale_loss("authors")
    assert list(authors.values()) == [1.0, 1.0, 1.0, 2.0, 4.0]
    with pytest.raises(ValueError, match="5 loss weights"):
        multiscale_loss("paper", weights=(1, 2, 3))


def _numpy_occlusion_loss(true, masks):
    """Per sample: block means of the true visibility at the masks' size, then each view's
    cross-entropy with its visible and occluded pixels weighted by 1 / (2 s) and 1 / (2 (1 - s))."""
    batch, height, width, views = masks.shape
    factor = true.shape[1] // height
    losses = np.zeros(batch)
    for b in range(batch):
        for view in range(views):
            visible = np.zeros((height, width))
            for y in range(height):
                for x in range(width):
                    visible[y, x] = true[b, y * factor:(y + 1) * factor, x * factor:(x + 1) * factor, view].mean()
            mask = np.clip(masks[b, :, :, view].astype(np.float64), 1e-7, 1 - 1e-7)
            share = np.clip((visible.mean() + masks[b, :, :, view].mean()) / 2, 1e-3, 1 - 1e-3)
            visible_term = visible * np.log(mask) / (2 * share)
            occluded_term = (1 - visible) * np.log(1 - mask) / (2 * (1 - share))
            cross_entropy = -(visible_term + occluded_term)
            losses[b] += cross_entropy.mean() / views
    return losses


def _occlusion_inputs(rng):
    """Two samples of true masks (16 x 24, 10 % occluded) and level-2 masks (4 x 6); sample 1's right t all visible."""
    true = (rng.random((2, 16, 24, 3)) > 0.1).astype(np.float32)
    true[1, ..., 0] = 1.0
    masks = rng.uniform(0.05, 0.95, (2, 4, 6, 3)).astype(np.float32)
    return true, masks


def test_occlusion_loss_is_the_class_balanced_cross_entropy_against_the_visible_share_of_each_level_2_pixel():
    true, masks = _occlusion_inputs(np.random.default_rng(0))
    loss = OcclusionLoss(reduction=None)
    per_sample = ops.convert_to_numpy(loss(ops.convert_to_tensor(true), ops.convert_to_tensor(masks)))
    np.testing.assert_allclose(per_sample, _numpy_occlusion_loss(true, masks), rtol=1e-5)


def test_occlusion_loss_holds_the_class_weights_constant_in_the_gradient():
    rng = np.random.default_rng(1)
    # Whole level-2 pixels visible or occluded (10 %), so that both classes are present as such.
    visible = (rng.random((2, 4, 6, 3)) > 0.1).astype(np.float32)
    true = np.repeat(np.repeat(visible, 4, axis=1), 4, axis=2)
    masks = rng.uniform(0.05, 0.95, visible.shape).astype(np.float32)
    # The mean over the batch of 2 (the default reduction) of d loss_b / d M with s fixed:
    # -(V / M / (2 s) - (1 - V) / (1 - M) / (2 (1 - s))) / (h w 3).
    gradient = _gradient(OcclusionLoss(), true, masks)
    share = np.clip((visible.mean(axis=(1, 2), keepdims=True) + masks.mean(axis=(1, 2), keepdims=True)) / 2,
                    1e-3, 1 - 1e-3)
    expected = -(visible / masks / (2 * share) - (1 - visible) / (1 - masks) / (2 * (1 - share))) / masks[0].size / 2
    np.testing.assert_allclose(gradient, expected, rtol=1e-4, atol=1e-7)


def test_occlusion_loss_names_inputs_that_are_not_three_masks():
    with pytest.raises(ValueError, match="3 visibility masks"):
        OcclusionLoss()(np.zeros((1, 8, 8, 9), np.float32), np.zeros((1, 2, 2, 3), np.float32))
    restored = keras.saving.deserialize_keras_object(keras.saving.serialize_keras_object(OcclusionLoss()))
    assert isinstance(restored, OcclusionLoss)
