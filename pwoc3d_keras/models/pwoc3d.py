"""The PWOC-3D network as a functional Keras model."""

import keras

from pwoc3d_keras.constants import PYRAMID_LEVELS
from pwoc3d_keras.contract import IMAGE_KEYS, OCCLUSION_VIEWS, PRED_OCCLUSION, PRED_SCENE_FLOW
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
from pwoc3d_keras.models.scene_flow_estimator import scene_flow_estimator

# The three images warped towards left t and their warp modes, in the order of
# every concatenation (and of the occlusion output's channels).
WARPED = tuple(zip(OCCLUSION_VIEWS, ("disparity", "flow", "cross")))


def _estimator_channels(level, feature_channels, search_range):
    """Input channels of a level's scene flow estimator: the three cost volumes
    (2r + 1, (2r + 1)^2, (2r + 1)^2), the features of left t, and below level 6
    the upsampled estimate and features (4 + 4)."""
    window = 2 * search_range + 1
    up = 0 if level == 6 else 8
    return window + 2 * window**2 + feature_channels + up


def _occlusion_channels(level, feature_channels):
    """Input channels of a level's occlusion estimator: the features of left t and
    the warped map, and below level 6 the upsampled features and mask (1 + 1)."""
    up = 0 if level == 6 else 2
    return 2 * feature_channels + up


def _pyramid_level(config, level, features, estimate, occlusion_up, estimators):
    """One coarse-to-fine step: warp, mask occlusions, correlate, estimate.

    `features` maps each image key to its level-`level` features,
    `estimate` is `(up_flow, up_feature)` from the level above (None at 6),
    `occlusion_up` the three `(up_feat, up_mask)` pairs from above (None at 6).
    Returns `(estimator outputs, masks, occlusion_up for the next level)`.
    """
    reference = features["left_t0"]
    warped = []
    for key, mode in WARPED:
        if estimate is None:
            warped.append(features[key])
        else:
            warp = SceneFlowWarp(mode, level, name=f"warp_{key}_{level}")
            warped.append(warp([features[key], estimate[0]]))

    masks, next_occlusion_up = [], []
    if config.occlusion:
        estimator = estimators["occlusion"][level]
        for index, (key, _) in enumerate(WARPED):
            parts = [reference, warped[index]]
            if occlusion_up is not None:
                parts += list(occlusion_up[index])
            occlusion_input = keras.layers.Concatenate(name=f"occlusion_input_{key}_{level}")(parts)
            outputs = estimator(occlusion_input)
            mask = outputs if level == 2 else outputs[0]
            if level != 2:
                next_occlusion_up.append(outputs[1:])
            masks.append(mask)
            warped[index] = OcclusionMask(name=f"mask_{key}_{level}")([warped[index], mask])

    costs = [
        CostVolume(config.search_range, dimension=1 if mode == "disparity" else 2,
                   name=f"cost_volume_{key}_{level}")([reference, warped[index]])
        for index, (key, mode) in enumerate(WARPED)
    ]
    parts = costs + [reference]
    if estimate is not None:
        parts += list(estimate)
    estimator_input = keras.layers.Concatenate(name=f"estimator_input_{level}")(parts)
    return estimators["scene_flow"][level](estimator_input), masks, next_occlusion_up


def build_graph(config):
    """The functional graph of PWOC-3D: `(inputs, outputs)` dicts.

    Inputs: IMAGE_KEYS, each (batch, H, W, 3) RGB in [0, 1], H, W >= 64.
    Outputs: "scene_flow" (batch, H, W, 4) in pixels; "level_6" ... "level_2"
    (batch, H64 / 2**l, W64 / 2**l, 4) in pixels / 20 ("level_2" refined);
    with occlusion, "occlusion" (batch, H64 / 4, W64 / 4, 3), the level-2
    soft visibility masks of right t, left t+1, right t+1.
    """
    inputs = {key: keras.Input(shape=(None, None, 3), name=key) for key in IMAGE_KEYS}
    images = Preprocessing(config.mean_pixel, name="preprocessing")(
        [inputs[key] for key in IMAGE_KEYS]
    )
    tower = feature_pyramid_network(config.feature_pyramid)
    pyramids = {key: tower(image) for key, image in zip(IMAGE_KEYS, images)}
    feature_channels = {level: output.shape[-1] for level, output in zip(PYRAMID_LEVELS, tower.outputs)}
    estimators = {
        "scene_flow": {
            level: scene_flow_estimator(level, _estimator_channels(level, feature_channels[level], config.search_range))
            for level in PYRAMID_LEVELS
        },
        "occlusion": {
            level: occlusion_estimator(level, _occlusion_channels(level, feature_channels[level]))
            for level in PYRAMID_LEVELS
        } if config.occlusion else {},
    }

    outputs = {}
    estimate, occlusion_up, masks = None, None, []
    for index, level in enumerate(PYRAMID_LEVELS):
        features = {key: pyramids[key][index] for key in IMAGE_KEYS}
        step, masks, occlusion_up = _pyramid_level(
            config, level, features, estimate, occlusion_up, estimators
        )
        if level != 2:
            outputs[f"level_{level}"], *estimate = step

    level_features, level_estimate = step
    residual = context_network()(
        keras.layers.Concatenate(name="context_input")([level_features, level_estimate])
    )
    refined = keras.layers.Add(name="refined_level_2")([level_estimate, residual])
    outputs["level_2"] = refined
    outputs[PRED_SCENE_FLOW] = Postprocessing(config.rescale_output, name="postprocessing")(
        [refined, inputs["left_t0"]]
    )
    if config.occlusion:
        outputs[PRED_OCCLUSION] = keras.layers.Concatenate(name="occlusion_masks")(masks)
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
    """

    def __init__(self, config=None, **kwargs):
        config = config if config is not None else PWOC3DConfig()
        if isinstance(config, dict):
            config = PWOC3DConfig.from_dict(config)
        inputs, outputs = build_graph(config)
        kwargs.setdefault("name", f"pwoc3d_{config.variant}")
        super().__init__(inputs=inputs, outputs=outputs, **kwargs)
        # The images are checked once, by `Preprocessing`, whose errors name the
        # image at fault; Keras' own input check would come first, with messages
        # that vary between Keras versions.
        self.input_spec = None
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
