"""Reconstruction: a rigid scene projected by hand and recovered."""

import numpy as np
import pytest

from pwoc3d_keras.reconstruction import scene_flow_to_3d

FOCAL, FOCAL_Y, BASELINE, CX, CY = 720.0, 710.0, 0.54, 9.5, 5.0


def _rigid_scene():
    """A tilted plane in front of the camera moved by a rotation about y and a translation.

    Returns the hand-projected scene flow `(12, 20, 4)` and the true points at t and t+1.
    """
    y, x = np.mgrid[0:12, 0:20].astype(np.float64)
    depth = 8.0 + 0.05 * x + 0.1 * y
    points_t0 = np.stack([(x - CX) * depth / FOCAL, (y - CY) * depth / FOCAL_Y, depth], axis=-1)
    angle = 0.02
    rotation = np.array([[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]])
    points_t1 = points_t0 @ rotation.T + np.array([0.3, -0.1, -0.5])
    x1 = FOCAL * points_t1[..., 0] / points_t1[..., 2] + CX
    y1 = FOCAL_Y * points_t1[..., 1] / points_t1[..., 2] + CY
    scene_flow = np.stack(
        [x1 - x, y1 - y, FOCAL * BASELINE / points_t0[..., 2], FOCAL * BASELINE / points_t1[..., 2]], axis=-1
    )
    return scene_flow, points_t0, points_t1


def test_rigid_scene_points_and_motion_are_recovered():
    scene_flow, points_t0, points_t1 = _rigid_scene()
    result = scene_flow_to_3d(scene_flow, FOCAL, BASELINE, (CX, CY), focal_y=FOCAL_Y)
    assert result["valid"].all()
    np.testing.assert_allclose(result["points_t0"], points_t0, rtol=1e-5, atol=0)
    np.testing.assert_allclose(result["points_t1"], points_t1, rtol=1e-5, atol=0)
    motion = points_t1 - points_t0
    scale = np.linalg.norm(motion, axis=-1)
    np.testing.assert_array_less(np.linalg.norm(result["motion"] - motion, axis=-1), 1e-5 * scale)


def test_unknown_values_are_excluded_and_nan():
    scene_flow, points_t0, _ = _rigid_scene()
    scene_flow[0, 0, 2] = 0.0
    scene_flow[0, 1, 3] = -1.0
    scene_flow[0, 2, 2] = np.nan
    scene_flow[0, 3, 0] = 1e10
    result = scene_flow_to_3d(scene_flow, FOCAL, BASELINE, (CX, CY), focal_y=FOCAL_Y)
    assert not result["valid"][0, :4].any() and result["valid"].sum() == 12 * 20 - 4
    assert np.isnan(result["points_t0"][0, :4]).all() and np.isnan(result["motion"][0, :4]).all()
    np.testing.assert_allclose(result["points_t0"][1:], points_t0[1:], rtol=1e-5)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"focal": 0.0}, "focal"),
        ({"baseline": -0.5}, "baseline"),
        ({"focal_y": np.nan}, "focal_y"),
        ({"principal_point": (1.0,)}, "principal_point"),
    ],
)
def test_bad_camera_parameters_are_named(kwargs, message):
    arguments = {"focal": FOCAL, "baseline": BASELINE, "principal_point": (CX, CY), **kwargs}
    with pytest.raises(ValueError, match=message):
        scene_flow_to_3d(np.ones((2, 2, 4)), **arguments)


def test_bad_scene_flow_shape_is_named():
    with pytest.raises(ValueError, match=r"\(height, width, 4\)"):
        scene_flow_to_3d(np.ones((2, 2, 3)), FOCAL, BASELINE, (CX, CY))
