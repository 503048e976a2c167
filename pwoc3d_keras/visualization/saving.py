"""Write the scene flow pictures as PNG files, each atomically."""

import os

import cv2

from pwoc3d_keras.io.atomic import atomic_path
from pwoc3d_keras.visualization.figures import DEFAULT_MAX_PANEL_WIDTH, mosaic, scene_flow_panels

# The input image is the user's own file; only what was computed is written.
_INPUT_PANELS = ("image",)


def save_visualization(
    folder,
    name,
    images,
    scene_flow,
    occlusion=None,
    ground_truth=None,
    valid=None,
    max_panel_width=DEFAULT_MAX_PANEL_WIDTH,
):
    """Write every panel of `scene_flow_panels` and the overview mosaic to `folder`.

    Files are `{name}_{key}.png` for the keys flow, d0, d1,
    occlusion_{all,right_t0,left_t1,right_t1} (with `occlusion`),
    outliers, error_{flow,d0,d1} (with `ground_truth`), at full resolution,
    and `{name}_overview.png` (panels at most `max_panel_width` wide).
    Arguments as `scene_flow_panels`. Returns the written paths in that
    order, the overview last.
    """
    panels = scene_flow_panels(images, scene_flow, occlusion, ground_truth, valid)
    written = []
    for key, panel in panels.items():
        if key not in _INPUT_PANELS:
            written.append(write_png(os.path.join(folder, f"{name}_{key}.png"), panel.image))
    written.append(write_png(os.path.join(folder, f"{name}_overview.png"), mosaic(panels, max_panel_width)))
    return written


def write_png(path, rgb):
    """Write uint8 RGB `(height, width, 3)` `rgb` to the PNG `path`, atomically; return `path`.

    OpenCV writes BGR, hence the channel swap.
    """
    with atomic_path(path) as tmp:
        if not cv2.imwrite(tmp, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise ValueError(f"{path}: OpenCV could not write the PNG")
    return os.fspath(path)
