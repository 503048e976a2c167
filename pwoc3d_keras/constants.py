"""Names and numbers shared by the model, the data pipelines and the tools.

Every tensor that crosses a module boundary is keyed by one of these names, so
that a dataset sample, a `tf.data` element and the model's inputs and outputs
line up without glue code.
"""

# The four input images, in the order of the paper: left and right camera at
# time t (t0) and t+1 (t1). Float32 RGB in [0, 1], shape (height, width, 3).
IMAGE_KEYS = ("left_t0", "right_t0", "left_t1", "right_t1")

# Model outputs.
# "scene_flow": (batch, height, width, 4) u, v, d0, d1 in pixels at input size.
# "level_6" ... "level_2": (batch, h_l, w_l, 4) the multi-scale estimates in
#   units of (full-resolution pixels) / 20; "level_2" is the refined one.
# "occlusion": (batch, h_2, w_2, 3) level-2 soft visibility masks (1 = visible)
#   of right_t0, left_t1 and right_t1 relative to left_t0 (full variant only).
SCENE_FLOW_KEY = "scene_flow"
PYRAMID_LEVELS = (6, 5, 4, 3, 2)
MULTISCALE_KEYS = tuple(f"level_{level}" for level in PYRAMID_LEVELS)
OCCLUSION_KEY = "occlusion"

# Flow larger than this in |u| or |v| marks "unknown" (the .sfl / Middlebury convention).
UNKNOWN_FLOW_THRESHOLD = 1e9

# Internal estimates are in full-resolution pixels divided by this factor.
FLOW_SCALE = 20.0

# Training targets: one float32 tensor (batch, height, width, 9) per output that
# a loss or metric reads:
#   channels 0..3 ground truth u, v, d0, d1 in pixels,
#   channels 4..7 validity of each of those channels (1 known, 0 unknown),
#   channel 8     foreground (1 = KITTI object map says foreground, else 0).
TARGET_CHANNELS = 9

# Mean pixels (RGB) of the authors' training sets.
MEAN_PIXELS = {
    "kitti": (0.3791041, 0.39846687, 0.38367166),
    "flyingthings3d": (0.424101, 0.40341005, 0.36796424),
    "spring": (0.21417567, 0.2714196, 0.29755503),
}
