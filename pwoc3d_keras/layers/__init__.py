"""Custom Keras layers of PWOC-3D (keras.ops only, serializable)."""

from pwoc3d_keras.layers.cost_volume import CostVolume, correlation, displacements
from pwoc3d_keras.layers.occlusion_mask import OcclusionMask
from pwoc3d_keras.layers.preprocessing import (
    Postprocessing,
    Preprocessing,
    network_size,
    resize_bilinear,
)
from pwoc3d_keras.layers.warp import SceneFlowWarp, bilinear_warp

__all__ = [
    "CostVolume",
    "OcclusionMask",
    "Postprocessing",
    "Preprocessing",
    "SceneFlowWarp",
    "bilinear_warp",
    "correlation",
    "displacements",
    "network_size",
    "resize_bilinear",
]
