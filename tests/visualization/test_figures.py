"""The overview: which panels appear, that they equal the standalone pictures, the mosaic size."""

import numpy as np
import pytest

from pwoc3d_keras.visualization import (
    disparity_pair_to_color,
    flow_to_color,
    occlusion_to_image,
    scene_flow_figure,
    scene_flow_panels,
)
from pwoc3d_keras.visualization.layout import GAP

H, W = 12, 20


def _sample():
    rng = np.random.default_rng(1)
    images = {"left_t0": rng.uniform(0, 1, (H, W, 3))}
    scene_flow = np.concatenate([rng.normal(0, 3, (H, W, 2)), rng.uniform(1, 40, (H, W, 2))], axis=-1)
    return images, scene_flow


def test_estimate_panels_equal_the_standalone_pictures():
    images, scene_flow = _sample()
    panels = scene_flow_panels(images, scene_flow)
    assert list(panels) == ["image", "flow", "d0", "d1"]
    np.testing.assert_array_equal(panels["flow"].image, flow_to_color(scene_flow[..., :2]))
    d0, d1 = disparity_pair_to_color(scene_flow[..., 2], scene_flow[..., 3])
    np.testing.assert_array_equal(panels["d0"].image, d0)
    np.testing.assert_array_equal(panels["d1"].image, d1)
    np.testing.assert_array_equal(panels["image"].image, np.round(255 * images["left_t0"]))


def test_occlusion_is_resized_to_the_input_grid():
    images, scene_flow = _sample()
    occlusion = np.ones((H // 4, W // 4, 3))
    occlusion[..., 2] = 0.0
    # Right t: visible at 0.90 on the left half and 0.86 on the right, as a
    # network's masks are: its panel spans black to white over that range.
    occlusion[:, : W // 8, 0], occlusion[:, W // 8 :, 0] = 0.90, 0.86
    panels = scene_flow_panels(images, scene_flow, occlusion=occlusion)
    assert panels["occlusion_left_t1"].image.shape == (H, W, 3)
    right_t = panels["occlusion_right_t0"]
    assert tuple(right_t.image[H // 2, 1]) == (255, 255, 255) and tuple(right_t.image[H // 2, -2]) == (0, 0, 0)
    assert right_t.title == "visible in right t, 0.860-0.900"
    assert panels["occlusion_all"].title == "visible in all three, 0.00-0.00"


def test_ground_truth_adds_error_panels_with_validity_from_unknown_markers():
    images, scene_flow = _sample()
    ground_truth = scene_flow.copy()
    ground_truth[0, 0, 0] = 1e10  # unknown flow
    ground_truth[0, 1, 2] = 0.0  # unknown d0
    ground_truth[5, 5, 3] += 10.0  # one d1 outlier
    panels = scene_flow_panels(images, scene_flow, ground_truth=ground_truth)
    assert {"outliers", "error_flow", "error_d0", "error_d1"} <= set(panels)
    assert "D2 0.4 %" in panels["error_d1"].title  # 1 of 240 pixels
    assert "SF 0.4 %" in panels["outliers"].title  # 1 of the 238 valid for all three
    assert tuple(panels["outliers"].image[5, 5]) == (215, 48, 39)


def test_mosaic_has_four_columns_and_one_row_per_group():
    images, scene_flow = _sample()
    figure = scene_flow_figure(images, scene_flow, np.ones((H, W, 3)), scene_flow, max_panel_width=10)
    assert figure.dtype == np.uint8
    assert figure.shape[1] == GAP + 4 * (10 + GAP)
    assert figure.shape[0] > 3 * (H // 2)


def test_missing_left_image_or_stray_validity_is_rejected():
    images, scene_flow = _sample()
    with pytest.raises(ValueError, match="left_t0"):
        scene_flow_figure({}, scene_flow)
    with pytest.raises(ValueError, match="ground_truth"):
        scene_flow_figure(images, scene_flow, valid=np.ones((H, W, 4)))
    with pytest.raises(ValueError, match=r"\(height, width, 4\)"):
        scene_flow_figure(images, scene_flow[..., :3])
