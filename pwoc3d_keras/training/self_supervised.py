"""Self-supervised training: PWOC-3D learns scene flow from the four images alone, by view synthesis.

The network's estimate at each pyramid level says where every pixel of left t
is in the other three images (the warps of `warp.warp_displacement`). Warping
those images back onto left t must reproduce it wherever the pixel is visible;
the census distance measures how well it does (`photometric.py`), the
visibility comes from the estimate's own geometry (`visibility.py`) or from the
network's occlusion masks, and an edge-aware smoothness term fills in where
the images say nothing. That gradient only sees a pixel or two around the
estimate, so a search term pulls each level towards where block matching of
the images puts the pixel (`block_matching.py`). No ground truth enters: the
loss reads the model's inputs and outputs, and `SelfSupervisedPWOC3D` computes
it in place of a compiled loss, so that `model.fit` trains on batches of
images only.
docs/self-supervised.md has the terms, their formulas and the choices' figures.
"""

import keras
from keras import ops

from pwoc3d_keras.constants import ESTIMATE_SCALE, PYRAMID_LEVELS
from pwoc3d_keras.contract import IMAGE_KEYS, MULTISCALE_KEYS, OCCLUSION_VIEWS, PRED_OCCLUSION
from pwoc3d_keras.layers.warp import bilinear_warp, warp_displacement
from pwoc3d_keras.models.pwoc3d import PWOC3D, WARPED
from pwoc3d_keras.training.block_matching import COARSE_LEVEL, FINE_LEVEL, search_target
from pwoc3d_keras.training.photometric import census_distance, census_transform, edge_aware_smoothness, level_image
from pwoc3d_keras.training.recipes import VISIBILITY_SOURCES
from pwoc3d_keras.training.visibility import projected_visibility

# Weights of the levels of MULTISCALE_KEYS (6, 5, 4, 3 and the refined 2). Level 6
# of a 128 x 256 crop is 2 x 4 pixels, little to compare, so it counts half.
# (A sixth term at the input size, the refined estimate upsampled as ARFlow
# does, slowed the fit of one scene: docs/self-supervised.md.)
LEVEL_WEIGHTS = (0.5, 1.0, 1.0, 1.0, 1.0)
SMOOTHNESS_WEIGHT = 0.1
SEARCH_WEIGHT = 1.0
# Which disparity tells how near a pixel is in each warped view (d0 at t, d1 at t+1).
_VIEW_DISPARITY = {"right_t0": 2, "left_t1": 3, "right_t1": 3}
_EPSILON = 1e-6


def _block_average(field, doublings):
    """`field` (batch, h, w, c) averaged over 2**doublings blocks; None stays None."""
    if field is None or doublings == 0:
        return field
    return ops.average_pool(field, 2**doublings, strides=2**doublings)


@keras.saving.register_keras_serializable(package="pwoc3d")
class SelfSupervisedLoss:
    """The self-supervised loss of PWOC-3D's outputs, given its four input images.

    For each level l with estimate E_l (batch, h, w, 4) (u, v, d0, d1 in
    full-resolution pixels / 20), the images I at that level (`level_image`)
    and, for each view k of OCCLUSION_VIEWS with its warp mode:

        W_k     = bilinear_warp(I_k, warp_displacement(E_l, mode_k, l))
        rho_k   = census_distance(census(I_left_t0), census(W_k))          (batch, h, w)
        V_k     = visibility of left t's pixels in view k (0 or 1, or the soft mask)
        P_l     = mean over k of  sum(V_k rho_k) / sum(V_k)                (batch,)
        S_l     = edge_aware_smoothness(E_l * 20 / 2**l, I_left_t0)        (batch,)
        M_l     = sum(C_l |E_l - T_l|) / sum(C_l) * 20 / 2**l                (batch,)

        loss    = mean over the batch of  sum over l of w_l (P_l + lambda S_l + mu M_l)

    with w = `level_weights`, lambda = `smoothness_weight`, mu =
    `search_weight`, and T_l the block matcher's match
    (`block_matching.search_target`, exhaustive at level `search_level`,
    refined down to level 1) where it is sure, without gradient: with C its
    confidence (1 where the match passes the left-right or forward-backward
    check, per channel), T_l = avg(C T) / avg(C) and C_l = avg(C), averaged
    over the 2**(l - 1) blocks of level l. Pixels hidden in a view, where
    every match is wrong, are left to P_l and S_l. V_k is a weight
    without gradient: `visibility="geometric"` takes `projected_visibility` of
    the pixel's landing point and disparity in view k (d0 for right t, d1 at
    t+1); "network" the model's `PRED_OCCLUSION` channel of view k, averaged over
    2**(l - 2) blocks (only models with occlusion; levels 3..6 then share the
    level-2 masks, the only ones the model outputs).

    Args:
        level_weights: five weights, for levels 6, 5, 4, 3 and the refined 2.
        smoothness_weight: lambda.
        visibility: one of `VISIBILITY_SOURCES`.
        search_weight: mu; 0 leaves the search out.
        search_level: the level of the block matcher's exhaustive search (its
            ranges are in that level's pixels).
    """

    def __init__(self, level_weights=LEVEL_WEIGHTS, smoothness_weight=SMOOTHNESS_WEIGHT, visibility="geometric",
                 search_weight=SEARCH_WEIGHT, search_level=COARSE_LEVEL):
        if visibility not in VISIBILITY_SOURCES:
            raise ValueError(f"visibility must be one of {VISIBILITY_SOURCES}, got {visibility!r}")
        if len(level_weights) != len(MULTISCALE_KEYS):
            raise ValueError(f"give {len(MULTISCALE_KEYS)} level weights, for levels 6..2; got {level_weights}")
        self.level_weights = tuple(float(w) for w in level_weights)
        self.smoothness_weight = float(smoothness_weight)
        self.visibility = visibility
        if not FINE_LEVEL <= int(search_level) <= max(PYRAMID_LEVELS):
            raise ValueError(f"search_level must be in {FINE_LEVEL}..{max(PYRAMID_LEVELS)}, got {search_level}")
        self.search_weight = float(search_weight)
        self.search_level = int(search_level)

    def __call__(self, images, outputs):
        """The loss, a scalar. `images`: the model's input dict; `outputs`: its output dict."""
        masks = None
        if self.visibility == "network":
            if PRED_OCCLUSION not in outputs:
                raise ValueError(
                    "visibility='network' needs the occlusion masks of the 'full' variant; this model has none "
                    "(use visibility='geometric')"
                )
            masks = ops.stop_gradient(ops.cast(outputs[PRED_OCCLUSION], "float32"))
        target = confidence = None
        if self.search_weight:
            target, confidence = search_target(images, self.search_level)
        total = 0.0
        for key, level, weight in zip(MULTISCALE_KEYS, PYRAMID_LEVELS, self.level_weights):
            if weight == 0.0:
                continue
            level_masks = _block_average(masks, level - 2)
            level_target = level_confidence = None
            if target is not None:
                # The mean of the sure matches in each block, and the share of them.
                level_confidence = _block_average(confidence, level - FINE_LEVEL)
                level_target = (_block_average(target * confidence, level - FINE_LEVEL)
                                / ops.maximum(level_confidence, _EPSILON))
            level_loss = self.level_loss(images, outputs[key], level, level_masks, level_target, level_confidence)
            total = total + weight * ops.mean(level_loss)
        return total

    def level_loss(self, images, estimate, level, masks=None, target=None, confidence=None):
        """P_l + lambda S_l + mu M_l of one level: (batch,).

        `masks`: the level's (batch, h, w, 3) visibility, or None (geometric);
        `target`: the search target on the level's grid, or None (no search term);
        `confidence`: its weight per pixel and channel C_l, or None (1 everywhere).
        """
        estimate = ops.cast(estimate, "float32")
        to_pixels = ESTIMATE_SCALE / 2.0**level
        pyramid = {key: level_image(ops.cast(images[key], "float32"), level) for key in IMAGE_KEYS}
        errors, _ = self.view_errors(pyramid, estimate, level, masks)
        photometric = ops.mean(ops.stack(errors, axis=-1), axis=-1)
        smoothness = edge_aware_smoothness(estimate * to_pixels, pyramid["left_t0"])
        loss = photometric + self.smoothness_weight * smoothness
        if target is not None:
            if confidence is None:
                confidence = ops.ones_like(target)
            deviation = ops.sum(confidence * ops.abs(estimate - target), axis=(1, 2, 3))
            search = deviation / (ops.sum(confidence, axis=(1, 2, 3)) + _EPSILON)
            loss = loss + self.search_weight * search * to_pixels
        return loss

    def view_errors(self, pyramid, estimate, level, masks=None):
        """Per view of OCCLUSION_VIEWS: its mean census distance over visible pixels (batch,), and its visibility.

        `pyramid`: the four images at the estimate's size, keyed by IMAGE_KEYS.
        Returns (list of three (batch,) errors, list of three (batch, h, w) visibilities).
        """
        reference = census_transform(pyramid["left_t0"])
        errors, visibilities = [], []
        for index, (view, mode) in enumerate(WARPED):
            dx, dy = warp_displacement(estimate, mode, level)
            warped = bilinear_warp(pyramid[view], dx, dy)
            distance = census_distance(reference, census_transform(warped))
            if masks is None:
                disparity = estimate[..., _VIEW_DISPARITY[view]] * (ESTIMATE_SCALE / 2.0**level)
                visible = projected_visibility(dx, dy, disparity)
            else:
                visible = masks[..., index]
            errors.append(ops.sum(visible * distance, axis=(1, 2)) / (ops.sum(visible, axis=(1, 2)) + _EPSILON))
            visibilities.append(visible)
        return errors, visibilities

    def get_config(self):
        return {"level_weights": self.level_weights, "smoothness_weight": self.smoothness_weight,
                "visibility": self.visibility, "search_weight": self.search_weight, "search_level": self.search_level}

    @classmethod
    def from_config(cls, config):
        return cls(**config)


@keras.saving.register_keras_serializable(package="pwoc3d")
class SelfSupervisedPWOC3D(PWOC3D):
    """PWOC-3D whose training loss is `SelfSupervisedLoss` of its inputs and outputs.

    Compile it without a loss; `fit` then takes batches of the four images
    alone (a dict keyed by IMAGE_KEYS). Targets, where a dataset has them,
    are never read: `compute_loss` ignores `y`. Same layers and weights as
    `PWOC3D`, so its weights load into one and back.

    Args:
        config: as `PWOC3D`.
        loss: a `SelfSupervisedLoss`, or its config dict; None for the defaults.
    """

    def __init__(self, config=None, loss=None, **kwargs):
        super().__init__(config, **kwargs)
        if not isinstance(loss, SelfSupervisedLoss):
            loss = SelfSupervisedLoss(**(loss or {}))
        self.self_supervised_loss = loss

    def compute_loss(self, x=None, y=None, y_pred=None, sample_weight=None, training=True):
        del y, sample_weight, training
        return self.self_supervised_loss(x, y_pred)

    def get_config(self):
        return {**super().get_config(), "loss": self.self_supervised_loss.get_config()}


def photometric_scores(images, scene_flow):
    """How well one full-resolution prediction explains the other views, for a report: a dict of floats.

    `images`: dict of (batch, H, W, 3); `scene_flow`: (batch, H, W, 4) in pixels
    (`PRED_SCENE_FLOW`). For each view of OCCLUSION_VIEWS, the mean census
    distance over the pixels `projected_visibility` calls visible
    ("census_" + view) and their share ("visible_" + view).
    """
    images = {key: ops.convert_to_tensor(value, "float32") for key, value in images.items()}
    estimate = ops.convert_to_tensor(scene_flow, "float32") / ESTIMATE_SCALE
    errors, visibilities = SelfSupervisedLoss().view_errors(images, estimate, level=0)
    scores = {}
    for view, error, visible in zip(OCCLUSION_VIEWS, errors, visibilities):
        scores[f"census_{view}"] = float(ops.convert_to_numpy(ops.mean(error)))
        scores[f"visible_{view}"] = float(ops.convert_to_numpy(ops.mean(visible)))
    return scores
