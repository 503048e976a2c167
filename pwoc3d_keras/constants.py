"""Numbers shared by the model, the data pipelines and the tools.

The names that key samples, outputs and targets are in `contract.py`.
"""

# Pyramid levels of the coarse-to-fine estimation, from coarsest to finest.
PYRAMID_LEVELS = (6, 5, 4, 3, 2)

# Flow larger than this in |u| or |v| marks "unknown" (the .sfl / Middlebury convention).
UNKNOWN_FLOW_THRESHOLD = 1e9

# Internal estimates are in full-resolution pixels divided by this factor.
FLOW_SCALE = 20.0

# Mean pixels (RGB) of the authors' training sets.
MEAN_PIXELS = {
    "kitti": (0.3791041, 0.39846687, 0.38367166),
    "flyingthings3d": (0.424101, 0.40341005, 0.36796424),
    "spring": (0.21417567, 0.2714196, 0.29755503),
}
