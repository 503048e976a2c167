"""Pictures of scene flow: flow and disparity colour codes, occlusion masks,
KITTI error maps, and the overview mosaic. NumPy and OpenCV only; every
picture is uint8 RGB `(height, width, 3)`."""

from pwoc3d_keras.visualization.disparity_color import disparity_pair_to_color, disparity_to_color
from pwoc3d_keras.visualization.error_maps import (
    disparity_error_image,
    disparity_outlier_image,
    flow_error_image,
    flow_outlier_image,
)
from pwoc3d_keras.visualization.figures import scene_flow_figure, scene_flow_panels
from pwoc3d_keras.visualization.flow_color import flow_to_color
from pwoc3d_keras.visualization.occlusion import occlusion_tile, occlusion_to_image, stretched_range
from pwoc3d_keras.visualization.saving import save_visualization

__all__ = [
    "disparity_error_image",
    "disparity_outlier_image",
    "disparity_pair_to_color",
    "disparity_to_color",
    "flow_error_image",
    "flow_outlier_image",
    "flow_to_color",
    "occlusion_tile",
    "occlusion_to_image",
    "save_visualization",
    "scene_flow_figure",
    "scene_flow_panels",
    "stretched_range",
]
