"""Training losses of PWOC-3D: multi-scale pretraining, robust fine-tuning, and optional occlusion supervision.

The scene flow losses read the training target of `contract.py`: `y_true` is a float32
tensor (batch, height, width, 9) with ground truth u, v, d0, d1 in pixels,
the validity of each and the foreground, taken apart by `unpack_target`. Each
returns one value per sample; Keras' default reduction
("sum_over_batch_size") then averages over the batch.
"""

import keras
from keras import ops

from pwoc3d_keras.constants import ESTIMATE_SCALE
from pwoc3d_keras.contract import MULTISCALE_KEYS, TARGET_CHANNELS, unpack_target
from pwoc3d_keras.layers.preprocessing import resize_bilinear

PIXEL_REDUCTIONS = ("mean", "sum")

# Per variant: (weight of each of MULTISCALE_KEYS, i.e. levels 6, 5, 4, 3 and
# the refined 2; how a level's per-pixel norms are reduced).
MULTISCALE_VARIANTS = {
    "authors": ((1.0, 1.0, 1.0, 2.0, 4.0), "mean"),
    "paper": ((0.005, 0.01, 0.02, 0.08, 0.32), "sum"),
}

# The input pixels per level-2 pixel, along each axis: what `OcclusionLoss` pools the true masks by.
OCCLUSION_LEVEL_FACTOR = 4
# `OcclusionLoss`'s bounds: a view all visible (or all occluded) would give its other class an
# infinite weight; a mask of exactly 0 or 1 an infinite log.
SHARE_BOUND = 1e-3
MASK_BOUND = 1e-7

# Exponent and offset of the authors' robust fine-tuning loss.
ROBUST_EXPONENT = 0.4
ROBUST_EPSILON = 0.01


def _check_target(y_true, loss_name):
    if y_true.shape[-1] != TARGET_CHANNELS:
        raise ValueError(
            f"{loss_name}: y_true must have {TARGET_CHANNELS} channels (gt u, v, d0, d1, "
            f"their validity, foreground); got shape {tuple(y_true.shape)}"
        )


def _check_estimate(y_pred, loss_name):
    if y_pred.shape[-1] != 4:
        raise ValueError(
            f"{loss_name}: y_pred must have 4 channels (u, v, d0, d1); got shape {tuple(y_pred.shape)}"
        )


def _resize_to(images, reference):
    """Bilinear resize of `images` to the height and width of `reference`.

    Half-pixel centres, no antialiasing (TF2 `image.resize`, as the authors);
    values are not rescaled. Sizes may be dynamic (KITTI frames differ).
    """
    size, own_size = tuple(reference.shape[1:3]), tuple(images.shape[1:3])
    if None not in size and own_size == size:
        return images
    shape = ops.shape(reference)
    return resize_bilinear(images, (shape[1], shape[2]))


def _safe_norm(x):
    """L2 norm over the last axis whose gradient is 0, not NaN, where x == 0.

    sqrt has an infinite derivative at 0, which a perfect pixel would turn into
    NaN weights; the inner `where` keeps that branch out of the gradient.
    """
    squared = ops.sum(ops.square(x), axis=-1)
    positive = squared > 0
    return ops.where(positive, ops.sqrt(ops.where(positive, squared, 1.0)), 0.0)


@keras.saving.register_keras_serializable(package="pwoc3d")
class MultiScaleLevelLoss(keras.losses.Loss):
    """Pretraining loss of one pyramid level.

    With E (batch, h, w, 4) the level's estimate in units of pixels / 20 and
    G = resize(scene flow of y_true, (h, w)) / 20 (bilinear, values unchanged):

        loss_b = reduce over (h, w) of || G_b - E_b ||_2   (norm over the 4 channels)

    where the reduction is the mean over pixels ("mean", the authors' code) or
    the sum ("sum", PWC-Net style as in the paper).

    Validity is ignored, as the authors do: FlyingThings3D, their pretraining
    set, has dense ground truth. Sparse ground truth belongs to `FineTuningLoss`.

    Args:
        pixel_reduction: "mean" or "sum" over the pixels of a sample.
        name, reduction, dtype: as `keras.losses.Loss`.

    Returns from `call`: (batch,) per-sample losses.
    """

    def __init__(
        self, pixel_reduction="mean", name="multiscale_level_loss", reduction="sum_over_batch_size", dtype=None
    ):
        if pixel_reduction not in PIXEL_REDUCTIONS:
            raise ValueError(f"pixel_reduction must be one of {PIXEL_REDUCTIONS}; got {pixel_reduction!r}")
        super().__init__(name=name, reduction=reduction, dtype=dtype)
        self.pixel_reduction = pixel_reduction

    def call(self, y_true, y_pred):
        _check_target(y_true, self.name)
        _check_estimate(y_pred, self.name)
        gt = _resize_to(unpack_target(y_true).scene_flow, y_pred) / ESTIMATE_SCALE
        norms = _safe_norm(gt - y_pred)
        if self.pixel_reduction == "mean":
            return ops.mean(norms, axis=(1, 2))
        return ops.sum(norms, axis=(1, 2))

    def get_config(self):
        return {**super().get_config(), "pixel_reduction": self.pixel_reduction}


def multiscale_loss(variant="authors", weights=None):
    """Losses and weights of the multi-scale pretraining, keyed by `MULTISCALE_KEYS`.

    The total is sum over levels l of weight_l * MultiScaleLevelLoss_l:
    "authors": weights (1, 1, 1, 2, 4) for levels 6, 5, 4, 3, refined 2, mean over pixels;
    "paper": weights (0.005, 0.01, 0.02, 0.08, 0.32), sum over pixels.
    `weights`, five numbers for levels 6..2, replace the variant's.

    Returns:
        (losses, loss_weights): two dicts for `model.compile(loss=..., loss_weights=...)`.
        The model's other outputs (`PRED_SCENE_FLOW`, `PRED_OCCLUSION`) get no loss.
    """
    if variant not in MULTISCALE_VARIANTS:
        raise ValueError(
            f"unknown multi-scale loss variant {variant!r}; choose one of {tuple(MULTISCALE_VARIANTS)}"
        )
    variant_weights, pixel_reduction = MULTISCALE_VARIANTS[variant]
    weights = variant_weights if weights is None else tuple(float(w) for w in weights)
    if len(weights) != len(MULTISCALE_KEYS):
        raise ValueError(f"give {len(MULTISCALE_KEYS)} loss weights, one per level 6..2; got {weights}")
    losses = {key: MultiScaleLevelLoss(pixel_reduction, name=f"{key}_loss") for key in MULTISCALE_KEYS}
    return losses, dict(zip(MULTISCALE_KEYS, weights))


@keras.saving.register_keras_serializable(package="pwoc3d")
class FineTuningLoss(keras.losses.Loss):
    """Robust loss for sparse ground truth (KITTI fine-tuning), on the `PRED_SCENE_FLOW` output.

    With P (batch, H', W', 4) the prediction in pixels, resized bilinearly to the
    ground-truth size (H, W) if it differs (values unchanged), G and V the scene
    flow and validity of `unpack_target(y_true)`, and M the pixels where all four
    channels of V are valid:

        r = ( sum over the 4 channels |G - P| / 20 + 0.01 ) ** 0.4
        loss_b = sum over M_b of r / |M_b|          (0 where |M_b| = 0)

    which is the authors' |G / 20 - E| with E = P / 20 in their internal units.

    The authors mask with the validity of d0 only. KITTI's d1 can be missing
    where d0 is known, and its unknown value is stored as 0, so their loss then
    pulls d1 towards 0; requiring all four channels valid avoids that.

    Returns from `call`: (batch,) per-sample losses.
    """

    def __init__(self, name="fine_tuning_loss", reduction="sum_over_batch_size", dtype=None):
        super().__init__(name=name, reduction=reduction, dtype=dtype)

    def call(self, y_true, y_pred):
        _check_target(y_true, self.name)
        _check_estimate(y_pred, self.name)
        prediction = _resize_to(y_pred, y_true)
        target = unpack_target(y_true)
        mask = ops.prod(target.valid, axis=-1)
        absolute = ops.sum(ops.abs(target.scene_flow - prediction), axis=-1) / ESTIMATE_SCALE
        robust = ops.power(absolute + ROBUST_EPSILON, ROBUST_EXPONENT)
        return ops.divide_no_nan(ops.sum(robust * mask, axis=(1, 2)), ops.sum(mask, axis=(1, 2)))


@keras.saving.register_keras_serializable(package="pwoc3d")
class OcclusionLoss(keras.losses.Loss):
    """Class-balanced binary cross-entropy of the level-2 occlusion masks against the true visibility.

    On `PRED_OCCLUSION`. A documented departure from the paper, whose masks
    learn without occlusion labels; for datasets that have them (the
    synthetic scenes). With M (batch, h, w, 3) the network's soft visibility
    of right t, left t+1 and right t+1 (1 = visible) and O (batch, H, W, 3)
    the true one at the input size, V = average_pool(O) over (H / h) x (W / w)
    blocks (the visible share of each level-2 pixel), and per sample and
    view the visible share s = (mean V + mean M) / 2 over (h, w):

        loss_b = mean over (h, w, 3) of -(V log M / (2 s) + (1 - V) log(1 - M) / (2 (1 - s)))

    so that the occluded pixels, 7-12 % of a view, carry half of its loss
    (IRR-PWC's balance, Hur and Roth, CVPR 2019). s is held constant in the
    gradient and kept within [0.001, 0.999]; M within [1e-7, 1 - 1e-7].
    Against the plain cross-entropy it raised the AUC of left t+1's mask,
    whose occlusions are the rarest (docs/training.md, "The occlusion masks").

    Args:
        name, reduction, dtype: as `keras.losses.Loss`.

    Returns from `call`: (batch,) per-sample losses.
    """

    def __init__(self, name="occlusion_loss", reduction="sum_over_batch_size", dtype=None):
        super().__init__(name=name, reduction=reduction, dtype=dtype)

    def call(self, y_true, y_pred):
        if y_true.shape[-1] != 3 or y_pred.shape[-1] != 3:
            raise ValueError(
                f"{self.name}: y_true and y_pred must be the 3 visibility masks (right t, left t+1, right t+1); "
                f"got shapes {tuple(y_true.shape)} and {tuple(y_pred.shape)}"
            )
        # Level 2 is a quarter of the input size (which is dynamic in a pipeline's graph).
        visible = ops.average_pool(y_true, OCCLUSION_LEVEL_FACTOR, strides=OCCLUSION_LEVEL_FACTOR, padding="valid")
        y_pred = ops.cast(y_pred, visible.dtype)
        share = 0.5 * (ops.mean(visible, axis=(1, 2), keepdims=True) + ops.mean(y_pred, axis=(1, 2), keepdims=True))
        share = ops.clip(ops.stop_gradient(share), SHARE_BOUND, 1.0 - SHARE_BOUND)
        masks = ops.clip(y_pred, MASK_BOUND, 1.0 - MASK_BOUND)
        visible_term = visible * ops.log(masks) / (2.0 * share)
        occluded_term = (1.0 - visible) * ops.log(1.0 - masks) / (2.0 * (1.0 - share))
        return -ops.mean(visible_term + occluded_term, axis=(1, 2, 3))
