"""The PWOC-3D network as a functional Keras model."""

import dataclasses
from typing import NamedTuple

import keras

from pwoc3d_keras.constants import PYRAMID_LEVELS
from pwoc3d_keras.contract import IMAGE_KEYS, MULTISCALE_KEYS, OCCLUSION_VIEWS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.layers import (
    CostVolume,
    OcclusionMask,
    Postprocessing,
    Preprocessing,
    SceneFlowWarp,
)
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.context_network import context_network
from pwoc3d_keras.models.feature_pyramid import feature_pyramid_network
from pwoc3d_keras.models.occlusion_estimator import occlusion_estimator
from pwoc3d_keras.models.precision import FLOAT32, resolve_policy
from pwoc3d_keras.models.scene_flow_estimator import scene_flow_estimator

# The three images warped towards left t and their warp modes, in the order of
# every concatenation (and of the occlusion output's channels).
WARPED = tuple(zip(OCCLUSION_VIEWS, ("disparity", "flow", "cross")))


class SceneFlowStep(NamedTuple):
    """What a level's scene flow estimator hands on.

    estimate: (batch, h, w, 4) u, v, d0, d1 in pixels / 20.
    features: (batch, h, w, 32 * width), the estimator's last features; level 2 only,
        for the context network.
    upsampled: above level 2, `(up_flow, up_feature)`, each (batch, 2h, 2w, 4),
        for the level below: up_flow drives its warps, both enter its estimator.
    """

    estimate: object
    features: object = None
    upsampled: tuple | None = None


class OcclusionStep(NamedTuple):
    """What a level's occlusion estimator hands on for one warped map.

    mask: (batch, h, w, 1) soft visibility, 1 = visible.
    upsampled: above level 2, `(up_feat, up_mask)`, each (batch, 2h, 2w, 1),
        for the same warped map at the level below.
    """

    mask: object
    upsampled: tuple | None = None


def _estimator_channels(level, feature_channels, search_range):
    """Input channels of a level's scene flow estimator.

    The three cost volumes (2r + 1, (2r + 1)^2, (2r + 1)^2), the features of
    left t and, below level 6, the upsampled estimate and features (4 + 4).
    """
    window = 2 * search_range + 1
    up = 0 if level == 6 else 8
    return window + 2 * window**2 + feature_channels + up


def _occlusion_channels(level, feature_channels):
    """Input channels of a level's occlusion estimator.

    The features of left t and of the warped map and, below level 6, the
    upsampled features and mask (1 + 1).
    """
    up = 0 if level == 6 else 2
    return 2 * feature_channels + up


def _estimate_scene_flow(estimator, level, estimator_input):
    outputs = estimator(estimator_input)
    if level == 2:
        features, estimate = outputs
        return SceneFlowStep(estimate, features=features)
    estimate, up_flow, up_feature = outputs
    return SceneFlowStep(estimate, upsampled=(up_flow, up_feature))


def _estimate_occlusion(estimator, level, occlusion_input):
    outputs = estimator(occlusion_input)
    if level == 2:
        return OcclusionStep(outputs)
    mask, up_feat, up_mask = outputs
    return OcclusionStep(mask, upsampled=(up_feat, up_mask))


def _pyramid_level(config, level, features, above, occlusions_above, estimators):
    """One coarse-to-fine step: warp, mask occlusions, correlate, estimate.

    `features` maps each image key to its level-`level` features, `above` is
    the `SceneFlowStep` of the level above and `occlusions_above` its three
    `OcclusionStep`s, one per warped map (both None at level 6).
    Returns `(SceneFlowStep, OcclusionSteps)`, the latter empty without occlusion.
    The warps, masking and cost volumes are float32 (see their layers); the
    concatenations feed convolutions and so compute in the network's policy.
    """
    policy = config.dtype_policy
    reference = features["left_t0"]
    warped = []
    for key, mode in WARPED:
        if above is None:
            warped.append(features[key])
        else:
            up_flow, _ = above.upsampled
            warp = SceneFlowWarp(mode, level, name=f"warp_{key}_{level}")
            warped.append(warp([features[key], up_flow]))

    occlusions = []
    if config.occlusion:
        for index, (key, _) in enumerate(WARPED):
            parts = [reference, warped[index]]
            if above is not None:
                parts += list(occlusions_above[index].upsampled)
            occlusion_input = keras.layers.Concatenate(name=f"occlusion_input_{key}_{level}", dtype=policy)(parts)
            occlusion = _estimate_occlusion(estimators["occlusion"][level], level, occlusion_input)
            occlusions.append(occlusion)
            warped[index] = OcclusionMask(name=f"mask_{key}_{level}")([warped[index], occlusion.mask])

    costs = [
        CostVolume(config.search_range, dimension=1 if mode == "disparity" else 2,
                   name=f"cost_volume_{key}_{level}")([reference, warped[index]])
        for index, (key, mode) in enumerate(WARPED)
    ]
    parts = costs + [reference]
    if above is not None:
        parts += list(above.upsampled)
    estimator_input = keras.layers.Concatenate(name=f"estimator_input_{level}", dtype=policy)(parts)
    return _estimate_scene_flow(estimators["scene_flow"][level], level, estimator_input), occlusions


def build_graph(config):
    """The functional graph of PWOC-3D: `(inputs, outputs)` dicts.

    Inputs: IMAGE_KEYS, each (batch, H, W, 3) RGB in [0, 1], H, W >= 64.
    Outputs: "scene_flow" (batch, H, W, 4) in pixels; "level_6" ... "level_2"
    (batch, H64 / 2**l, W64 / 2**l, 4) in pixels / 20 ("level_2" refined);
    with occlusion, "occlusion" (batch, H64 / 4, W64 / 4, 3), the level-2
    soft visibility masks of right t, left t+1, right t+1.

    The convolutions compute in `config.dtype_policy` (a resolved policy
    name); the outputs are float32 under every policy, cast by float32
    layers at the end, so that losses and metrics sum in float32.
    """
    policy = config.dtype_policy
    inputs = {key: keras.Input(shape=(None, None, 3), name=key) for key in IMAGE_KEYS}
    images = Preprocessing(config.mean_pixel, name="preprocessing")(
        [inputs[key] for key in IMAGE_KEYS]
    )
    tower = feature_pyramid_network(policy, config.feature_pyramid, config.width)
    pyramids = {key: tower(image) for key, image in zip(IMAGE_KEYS, images)}
    feature_channels = {level: output.shape[-1] for level, output in zip(PYRAMID_LEVELS, tower.outputs)}
    estimators = {
        "scene_flow": {
            level: scene_flow_estimator(
                level, _estimator_channels(level, feature_channels[level], config.search_range), policy,
                config.width)
            for level in PYRAMID_LEVELS
        },
        "occlusion": {
            level: occlusion_estimator(level, _occlusion_channels(level, feature_channels[level]), policy,
                                       config.width)
            for level in PYRAMID_LEVELS
        } if config.occlusion else {},
    }

    # Per level, its SceneFlowStep and its OcclusionSteps; level l reads those of l + 1.
    steps, occlusions = {}, {}
    for index, level in enumerate(PYRAMID_LEVELS):
        features = {key: pyramids[key][index] for key in IMAGE_KEYS}
        steps[level], occlusions[level] = _pyramid_level(
            config, level, features, steps.get(level + 1), occlusions.get(level + 1), estimators
        )

    finest = steps[2]
    context_input = keras.layers.Concatenate(name="context_input", dtype=policy)([finest.features, finest.estimate])
    residual = context_network(policy, context_input.shape[-1], config.width)(context_input)
    refined = keras.layers.Add(name="refined_level_2", dtype=FLOAT32)([finest.estimate, residual])
    outputs = {
        key: keras.layers.Activation("linear", name=f"output_level_{level}", dtype=FLOAT32)(steps[level].estimate)
        for key, level in zip(MULTISCALE_KEYS[:-1], PYRAMID_LEVELS[:-1])
    }
    outputs[MULTISCALE_KEYS[-1]] = refined
    outputs[PRED_SCENE_FLOW] = Postprocessing(config.rescale_output, name="postprocessing")(
        [refined, inputs["left_t0"]]
    )
    if config.occlusion:
        outputs[PRED_OCCLUSION] = keras.layers.Concatenate(name="occlusion_masks", dtype=FLOAT32)(
            [occlusion.mask for occlusion in occlusions[2]]
        )
    return inputs, outputs


def as_image_dict(images):
    """Accept the four images as a dict keyed by IMAGE_KEYS or a sequence in that order."""
    if isinstance(images, dict):
        if set(images) != set(IMAGE_KEYS):
            raise ValueError(
                f"PWOC-3D takes exactly the four images {IMAGE_KEYS}, got keys {sorted(images)}"
            )
        return {key: images[key] for key in IMAGE_KEYS}
    if isinstance(images, (list, tuple)):
        if len(images) != len(IMAGE_KEYS):
            raise ValueError(
                f"PWOC-3D takes exactly four images {IMAGE_KEYS}, got {len(images)}"
            )
        return dict(zip(IMAGE_KEYS, images))
    raise ValueError(
        f"PWOC-3D takes four images as a dict or a list, got {type(images).__name__}"
    )


@keras.saving.register_keras_serializable(package="pwoc3d")
class PWOC3D(keras.Model):
    """PWOC-3D: occlusion-aware stereo scene flow (Saxena et al., IEEE IV 2019).

    A functional model built from a `PWOC3DConfig`. Call it with a dict
    keyed by `IMAGE_KEYS` ("left_t0", "right_t0", "left_t1", "right_t1") or a
    list in that order, each (batch, H, W, 3) RGB in [0, 1]; it returns the
    dict described in `build_graph`. The one feature tower is shared by the
    four images.

    The dtype policy is `config.dtype_policy` or, when that is None, Keras'
    global policy at construction; `pwoc3d_config` holds the resolved name,
    so that `get_config` and `.keras` files keep it.
    """

    def __init__(self, config=None, **kwargs):
        config = config if config is not None else PWOC3DConfig()
        if isinstance(config, dict):
            config = PWOC3DConfig.from_dict(config)
        config = dataclasses.replace(config, dtype_policy=resolve_policy(config.dtype_policy))
        inputs, outputs = build_graph(config)
        kwargs.setdefault("name", f"pwoc3d_{config.variant}")
        super().__init__(inputs=inputs, outputs=outputs, **kwargs)
        # The images are checked once, by `Preprocessing`, whose errors name the
        # image at fault; Keras' own input check would come first, with messages
        # that vary between Keras versions.
        self.input_spec = None
        # Functional models take the global policy; compile reads this one to
        # wrap the optimizer in a LossScaleOptimizer under mixed_float16.
        self.dtype_policy = config.dtype_policy
        self.pwoc3d_config = config

    def __call__(self, inputs, *args, **kwargs):
        # A list is keyed in IMAGE_KEYS order rather than Keras' sorted-key order.
        return super().__call__(as_image_dict(inputs), *args, **kwargs)

    def get_config(self):
        return {"config": self.pwoc3d_config.to_dict(), "name": self.name, "trainable": self.trainable}

    @classmethod
    def from_config(cls, config):
        config = dict(config)
        return cls(PWOC3DConfig.from_dict(config.pop("config")), **config)
