"""Numbers shared by the model, the data pipelines and the tools.

The names that key samples, outputs and targets are in `contract.py`.
"""

# The network's variants, from the simplest to the paper's model (see `models.config`).
VARIANTS = ("basic", "fpn", "full")

# Pyramid levels of the coarse-to-fine estimation, from coarsest to finest.
PYRAMID_LEVELS = (6, 5, 4, 3, 2)
# Six stride-2 stages: the network runs at a multiple of 2**6, and its coarsest
# level must hold at least one pixel, so this is also the smallest input side.
SIZE_MULTIPLE = 64


def network_side(side):
    """The side (an int) the network runs an input side at: the nearest multiple of SIZE_MULTIPLE.

    Half to even (Python's `round`, like the authors' `tf.round`): 160 px runs at 128.
    `layers.preprocessing.network_size` applies it to tensors too.
    """
    return round(side / SIZE_MULTIPLE) * SIZE_MULTIPLE


# Flow larger than this in |u| or |v| marks "unknown" (the .sfl / Middlebury convention).
UNKNOWN_FLOW_THRESHOLD = 1e9

# Internal estimates (the levels' outputs, the warps' inputs) are in
# full-resolution pixels divided by this factor.
ESTIMATE_SCALE = 20.0

# The KITTI components of scene flow: d0, d1, the optical flow, all four.
KITTI_COMPONENTS = ("D1", "D2", "Fl", "SF")
# A KITTI outlier: an error above OUTLIER_PIXELS and above OUTLIER_FRACTION of
# the ground truth's magnitude.
OUTLIER_PIXELS = 3.0
OUTLIER_FRACTION = 0.05

# The datasets with ground truth, which `pwoc3d evaluate` scores; and those a
# training recipe may read (`training.recipes`): all but Spring, and folders of
# stereo sequences without ground truth ("sequences", self-supervised training).
# `training.sources.dataset_split` reads them all.
DATASETS = ("synthetic", "flyingthings3d", "kitti", "spring")
TRAINING_DATASETS = ("synthetic", "flyingthings3d", "kitti", "sequences")

# Mean pixels (RGB) of the authors' training sets.
MEAN_PIXELS = {
    "kitti": (0.3791041, 0.39846687, 0.38367166),
    "flyingthings3d": (0.424101, 0.40341005, 0.36796424),
    "spring": (0.21417567, 0.2714196, 0.29755503),
}

# The Keras dtype policies PWOC-3D runs under, by the name of `--precision`
# (the dtype its convolutions compute in). Weights are float32 in all three.
PRECISIONS = {"float32": "float32", "bfloat16": "mixed_bfloat16", "float16": "mixed_float16"}

# `--distribute`: one device, TensorFlow's MirroredStrategy (one host),
# TensorFlow's several hosts (refused, see training/distribution.py), Keras'
# DataParallel (JAX, one host or several).
DISTRIBUTIONS = ("none", "mirrored", "multi-worker", "data-parallel")
