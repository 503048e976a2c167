"""The data contract: what a dataset sample, the model's outputs and a training target hold.

Every tensor that crosses a module boundary is keyed by one of these names, so that a
dataset sample, a `tf.data` element and the model's inputs and outputs line up without
glue code. Two families of keys share some spellings: ground-truth keys (`GT_*`) name
what a dataset sample carries, prediction keys (`PRED_*`, `MULTISCALE_KEYS`) name what
the model and a `Predictor` return. `GT_SCENE_FLOW` and `PRED_SCENE_FLOW` are both the
string "scene_flow"; code names the one it means.

A dataset sample is a dict of float32 arrays, all in left_t0's pixel grid unless noted:

    key                     shape (SAMPLE_SHAPES)   meaning
    left_t0 ... right_t1    (height, width, 3)      RGB in [0, 1] (IMAGE_KEYS)
    scene_flow              (height, width, 4)      ground truth u, v, d0, d1 in pixels, 0 where unknown
    valid                   (height, width, 4)      1 where that channel is known (u and v share)
    scene_flow_backward,    (height, width, 4)      the same for the reversed quadruple
      valid_backward                                (left_t1, right_t1, left_t0, right_t0), left_t1's grid
    object_map              (height, width)         1 = foreground (KITTI obj_map > 0), 0 = background
    occlusion               (height, width, 3)      synthetic only: 1 = visible in OCCLUSION_VIEWS

Test-split samples carry only the four images.

A training target is one float32 tensor (batch, height, width, TARGET_CHANNELS):

    target = concat(scene_flow (4), valid (4), foreground (1))

channels 0..3 the ground truth u, v, d0, d1 in pixels, 4..7 the validity of each,
8 the foreground (`object_map`, or 0 where the sample has none). Losses and metrics
take it as `y_true` and read it with `unpack_target`.
"""

from typing import NamedTuple

from pwoc3d_keras.constants import PYRAMID_LEVELS

# The four input images, in the order of the paper: left and right camera at time
# t (t0) and t+1 (t1).
IMAGE_KEYS = ("left_t0", "right_t0", "left_t1", "right_t1")

# Ground-truth keys of a dataset sample.
GT_SCENE_FLOW = "scene_flow"
GT_VALID = "valid"
GT_SCENE_FLOW_BACKWARD = "scene_flow_backward"
GT_VALID_BACKWARD = "valid_backward"
GT_OBJECT_MAP = "object_map"
GT_OCCLUSION = "occlusion"

FORWARD_KEYS = (GT_SCENE_FLOW, GT_VALID)
BACKWARD_KEYS = (GT_SCENE_FLOW_BACKWARD, GT_VALID_BACKWARD)
# Maps of left_t0's grid that have no counterpart in left_t1's grid.
LEFT_T0_ONLY_KEYS = (GT_OBJECT_MAP, GT_OCCLUSION)

# Per-key shape of a sample's value; None where it varies between datasets.
SAMPLE_SHAPES = {
    **{key: (None, None, 3) for key in IMAGE_KEYS},
    GT_SCENE_FLOW: (None, None, 4),
    GT_VALID: (None, None, 4),
    GT_SCENE_FLOW_BACKWARD: (None, None, 4),
    GT_VALID_BACKWARD: (None, None, 4),
    GT_OBJECT_MAP: (None, None),
    GT_OCCLUSION: (None, None, 3),
}
# Every key a sample may carry, in this order.
SAMPLE_KEYS = tuple(SAMPLE_SHAPES)
# What a training batch is made of (the images, the forward target and the
# foreground of the bg/fg metrics); a temporal flip also reads BACKWARD_KEYS.
TRAINING_KEYS = IMAGE_KEYS + FORWARD_KEYS + (GT_OBJECT_MAP,)

# Prediction keys: the model's outputs.
# PRED_SCENE_FLOW: (batch, height, width, 4) u, v, d0, d1 in pixels at input size.
# MULTISCALE_KEYS "level_6" ... "level_2": (batch, h_l, w_l, 4) the multi-scale
#   estimates in units of (full-resolution pixels) / 20; "level_2" is the refined one.
# PRED_OCCLUSION: (batch, h_2, w_2, 3) level-2 soft visibility masks (1 = visible),
#   full variant only.
PRED_SCENE_FLOW = "scene_flow"
MULTISCALE_KEYS = tuple(f"level_{level}" for level in PYRAMID_LEVELS)
PRED_OCCLUSION = "occlusion"

# The channel order of both occlusion maps (`GT_OCCLUSION`, `PRED_OCCLUSION`): the
# visibility, seen from left_t0, of each pixel in these three images.
OCCLUSION_VIEWS = ("right_t0", "left_t1", "right_t1")

TARGET_CHANNELS = 9


class Target(NamedTuple):
    """A training target taken apart: scene_flow and valid (..., 4), foreground (...)."""

    scene_flow: object
    valid: object
    foreground: object


def check_sample_keys(keys):
    """Raise ValueError naming what is wrong with a source's `sample_keys`.

    Every key must be one of `SAMPLE_KEYS`, the four images must be there, and
    ground truth comes with its validity.
    """
    unknown = [key for key in keys if key not in SAMPLE_SHAPES]
    if unknown:
        raise ValueError(f"source.sample_keys {keys}: unknown keys {unknown}; known are {SAMPLE_KEYS}")
    missing = [key for key in IMAGE_KEYS if key not in keys]
    if GT_SCENE_FLOW in keys and GT_VALID not in keys:
        missing.append(GT_VALID)
    if missing:
        raise ValueError(f"source.sample_keys {keys} lacks {missing}")


def image_paths(path_of):
    """{image key: path_of(camera, time)} of a sample's four images, in the order of `IMAGE_KEYS`.

    `path_of` takes the camera, "left" or "right", and the time, 0 (t) or 1
    (t+1), of the key ("right_t1": "right", 1), so that a reader writes its
    folder layout once rather than once per image.
    """
    paths = {}
    for key in IMAGE_KEYS:
        camera, time = key.split("_t")
        paths[key] = path_of(camera, int(time))
    return paths


def pack_target(scene_flow, valid, foreground=None):
    """The training target (..., height, width, 9) of ground truth in plain `tf` ops.

    Args:
        scene_flow, valid: float32 (..., height, width, 4) `GT_SCENE_FLOW`, `GT_VALID`.
        foreground: float32 (..., height, width), `GT_OBJECT_MAP`; None for a sample
            without one, which counts as background everywhere.
    """
    # Imported here so that the models and the command line, which read the keys
    # above, do not load TensorFlow on the JAX and PyTorch backends.
    import tensorflow as tf

    if foreground is None:
        foreground = tf.zeros_like(scene_flow[..., 0])
    return tf.concat([scene_flow, valid, foreground[..., tf.newaxis]], axis=-1)


def unpack_target(target):
    """A `Target` of the three parts of `target` (..., 9), by slicing (any backend's tensors)."""
    return Target(target[..., 0:4], target[..., 4:8], target[..., 8])
