"""The scene flow overview: estimate, occlusion and errors as captioned panels in one mosaic.

Layout (rows appear only when their inputs are given), columns per quantity:

    left image t          | optical flow       | disparity t (d0)  | disparity t+1 (d1)
    visible in all three  | visible in left t+1| visible in right t| visible in right t+1
    scene flow outliers   | flow error         | d0 error          | d1 error

Each occlusion mask sits below the quantity whose warp it gates (flow warps
left t+1, d0 right t, d1 right t+1). d0 and d1 share one colour scale.
"""

from typing import NamedTuple

import cv2
import numpy as np

from pwoc3d_keras.contract import OCCLUSION_VIEWS
from pwoc3d_keras.evaluation.kitti import outliers
from pwoc3d_keras.visualization import _checks, layout
from pwoc3d_keras.visualization.disparity_color import disparity_pair_to_color, known_disparity
from pwoc3d_keras.visualization.error_maps import (
    disparity_errors,
    error_to_color,
    flow_errors,
    outlier_to_color,
)
from pwoc3d_keras.visualization.flow_color import flow_to_color, known_flow
from pwoc3d_keras.visualization.occlusion import OCCLUSION_TITLES, occlusion_to_image, range_caption, stretched_range


class Panel(NamedTuple):
    """One picture of the overview: its caption and uint8 RGB `(height, width, 3)` image."""

    title: str
    image: np.ndarray


ROWS = (
    ("image", "flow", "d0", "d1"),
    ("occlusion_all", "occlusion_left_t1", "occlusion_right_t0", "occlusion_right_t1"),
    ("outliers", "error_flow", "error_d0", "error_d1"),
)
DEFAULT_MAX_PANEL_WIDTH = 640


def scene_flow_figure(
    images, scene_flow, occlusion=None, ground_truth=None, valid=None, max_panel_width=DEFAULT_MAX_PANEL_WIDTH
):
    """Return the overview mosaic, uint8 RGB; arguments as `scene_flow_panels`.

    Panels wider than `max_panel_width` px are shrunk (None keeps full size)
    so that a KITTI frame gives a picture a screen can show.
    """
    return mosaic(scene_flow_panels(images, scene_flow, occlusion, ground_truth, valid), max_panel_width)


def mosaic(panels, max_panel_width=DEFAULT_MAX_PANEL_WIDTH):
    """Arrange a `scene_flow_panels` dict into the `ROWS` layout, captioned."""
    rows = []
    for keys in ROWS:
        row = [_captioned(panels[key], max_panel_width) for key in keys if key in panels]
        if row:
            rows.append(row)
    return layout.grid(rows)


def scene_flow_panels(images, scene_flow, occlusion=None, ground_truth=None, valid=None):
    """Render every panel of the overview at the input resolution.

    - `images`: mapping with "left_t0", RGB `(height, width, 3)`, float in
      [0, 1] or uint8.
    - `scene_flow`: float `(height, width, 4)` u, v, d0, d1 in pixels.
    - `occlusion`: optional soft visibility `(h, w, 3)` of right t, left t+1,
      right t+1 in [0, 1], at any resolution (the model's comes at level 2);
      resized bilinearly to `(height, width)`. Each mask, and their product,
      is shown on its own range (`occlusion.stretched_range`), printed in
      its caption: a network's masks often differ by hundredths.
    - `ground_truth`: optional `(height, width, 4)`; `valid` its
      `(height, width, 4)` validity (default: flow known where |u|, |v| <=
      1e9 and finite, disparities where > 0). Error maps are dilated, as in
      the KITTI devkit, so that sparse ground truth stays visible.

    Returns a dict from the `ROWS` keys present to `Panel(title, image)`,
    each image uint8 RGB `(height, width, 3)`.
    """
    scene_flow = _checks.field(scene_flow, "scene_flow", channels=4)
    panels = {"image": Panel("left image t", _left_image(images, scene_flow.shape))}
    panels.update(_estimate_panels(scene_flow))
    if occlusion is not None:
        panels.update(_occlusion_panels(occlusion, scene_flow.shape))
    if ground_truth is not None:
        panels.update(_error_panels(scene_flow, ground_truth, valid))
    elif valid is not None:
        raise ValueError("valid was given without ground_truth")
    return panels


def _captioned(panel, max_panel_width):
    return layout.caption(layout.fit_width(panel.image, max_panel_width), panel.title)


def _left_image(images, shape):
    """The left t image as uint8 RGB, checked against the scene flow grid `shape`."""
    if "left_t0" not in images:
        raise ValueError(f"images must contain 'left_t0', got keys {sorted(images)}")
    image = np.asarray(images["left_t0"])
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"images['left_t0']: expected shape (height, width, 3), got {image.shape}")
    _checks.same_grid("images['left_t0']", image.shape, "scene_flow", shape)
    if image.dtype == np.uint8:
        return image
    if not np.all(np.isfinite(image)) or image.min() < 0 or image.max() > 1:
        raise ValueError("images['left_t0']: a float image must lie in [0, 1] without NaN")
    return np.round(255 * image).astype(np.uint8)


def _estimate_panels(scene_flow):
    """Flow and the two disparities, with their colour scales in the titles."""
    flow = scene_flow[..., :2]
    known = known_flow(flow)
    radius = np.hypot(*np.where(known[..., None], flow, 0.0).transpose(2, 0, 1))
    max_flow = float(radius.max()) if radius.max() > 0 else 1.0
    disparities = scene_flow[..., 2:]
    known_d = known_disparity(disparities)
    max_disparity = float(disparities[known_d].max()) if known_d.any() else 1.0
    d0, d1 = disparity_pair_to_color(disparities[..., 0], disparities[..., 1], max_disparity)
    return {
        "flow": Panel(f"optical flow, saturated at {max_flow:.1f} px", flow_to_color(flow, max_flow)),
        "d0": Panel(f"disparity t (d0), 0-{max_disparity:.0f} px", d0),
        "d1": Panel(f"disparity t+1 (d1), 0-{max_disparity:.0f} px", d1),
    }


def _occlusion_panels(occlusion, shape):
    """The three masks at the scene flow resolution, and their product."""
    occlusion = _checks.field(occlusion, "occlusion", channels=3)
    height, width = shape[:2]
    resized = cv2.resize(occlusion.astype(np.float32), (width, height), interpolation=cv2.INTER_LINEAR)
    # Bilinear weights are convex, but float32 round-off may step just past [0, 1].
    resized = np.clip(resized.astype(np.float64), 0.0, 1.0)
    masks = {f"occlusion_{name}": (title, resized[..., i])
             for i, (name, title) in enumerate(zip(OCCLUSION_VIEWS, OCCLUSION_TITLES))}
    masks["occlusion_all"] = ("visible in all three", np.prod(resized, axis=-1))
    panels = {}
    for key, (title, mask) in masks.items():
        value_range = stretched_range(mask)
        panels[key] = Panel(range_caption(title, value_range), occlusion_to_image(mask, value_range))
    return panels


def _error_panels(scene_flow, ground_truth, valid):
    """KITTI error maps of flow, d0, d1 and the scene flow outlier map, with outlier rates."""
    ground_truth = _checks.field(ground_truth, "ground_truth", channels=4)
    _checks.same_grid("ground_truth", ground_truth.shape, "scene_flow", scene_flow.shape)
    valid = _ground_truth_validity(ground_truth, valid)
    # Keyed as `evaluation.kitti.component_errors`, whose SF rule combines them.
    errors = {
        "Fl": flow_errors(scene_flow[..., :2], ground_truth[..., :2], valid[..., 0] & valid[..., 1]),
        "D1": disparity_errors(scene_flow[..., 2], ground_truth[..., 2], valid[..., 2]),
        "D2": disparity_errors(scene_flow[..., 3], ground_truth[..., 3], valid[..., 3]),
    }
    names = {"Fl": "flow", "D1": "d0", "D2": "d1"}
    panels = {}
    for component, (error, magnitude, mask) in errors.items():
        rate = _percent(outliers(errors, component), mask)
        panels[f"error_{names[component]}"] = Panel(
            f"{names[component]} error, {component} {rate}", error_to_color(error, magnitude, mask, dilate=True)
        )
    outlier = outliers(errors, "SF")
    all_valid = np.all([mask for _, _, mask in errors.values()], axis=0)
    panels["outliers"] = Panel(
        f"scene flow outliers, SF {_percent(outlier, all_valid)}", outlier_to_color(outlier, all_valid, dilate=True)
    )
    return panels


def _ground_truth_validity(ground_truth, valid):
    """Boolean `(height, width, 4)` validity, given or derived from the unknown-value markers."""
    if valid is None:
        flow_known = known_flow(ground_truth[..., :2])
        return np.concatenate(
            [np.stack([flow_known, flow_known], axis=-1), known_disparity(ground_truth[..., 2:])], axis=-1
        )
    valid = np.asarray(valid)
    if valid.shape != ground_truth.shape:
        raise ValueError(f"valid: expected shape {ground_truth.shape}, got {valid.shape}")
    if valid.dtype != bool and not np.all(np.isfinite(valid)):
        raise ValueError("valid: validity mask contains NaN or infinite values")
    return valid.astype(bool)


def _percent(outlier, valid):
    """Outlier rate over the valid pixels as text, "n/a" when none is valid."""
    count = int(valid.sum())
    return f"{100.0 * np.sum(outlier & valid) / count:.1f} %" if count else "n/a"
