"""Geometry: a rigid scene projected by hand and recovered, KITTI calibration, PLY bytes by hand."""

import struct

import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.geometry import read_kitti_calibration, scene_flow_to_3d, write_ply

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


P_RECT_00 = (721.5377, 0, 609.5593, 0, 0, 721.5377, 172.854, 0, 0, 0, 1, 0)
P_RECT_02 = (721.5377, 0, 609.5593, 44.85728, 0, 721.5377, 172.854, 0.2163791, 0, 0, 1, 0.002745884)
P_RECT_03 = (721.5377, 0, 609.5593, -339.5242, 0, 721.5377, 172.854, 2.199936, 0, 0, 1, 0.002729905)


def _calib_line(key, values):
    """One `KEY: v1 v2 ...` line in the devkit's %e notation."""
    return f"{key}: " + " ".join(f"{value:.6e}" for value in values)


# KITTI's calib_cam_to_cam.txt layout (values of a 2011_09_26 drive), abridged.
KITTI_CALIB = "\n".join(
    [
        "calib_time: 09-Jan-2012 13:57:47",
        _calib_line("corner_dist", [0.0995]),
        _calib_line("S_02", [1392, 512]),
        _calib_line("P_rect_00", P_RECT_00),
        _calib_line("S_rect_02", [1242, 375]),
        _calib_line("P_rect_02", P_RECT_02),
        _calib_line("P_rect_03", P_RECT_03),
    ]
) + "\n"


def test_kitti_calibration_gives_focal_centre_and_baseline(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(KITTI_CALIB)
    focal, principal_point, baseline = read_kitti_calibration(path)
    assert focal == pytest.approx(721.5377)
    assert principal_point == pytest.approx((609.5593, 172.854))
    assert baseline == pytest.approx((44.85728 + 339.5242) / 721.5377)


def test_kitti_calibration_errors_name_the_key(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(KITTI_CALIB.replace("P_rect_03", "P_rect_13"))
    with pytest.raises(FormatError, match="P_rect_03"):
        read_kitti_calibration(path)
    path.write_text(KITTI_CALIB.replace("-3.395242e+02", "3.395242e+03"))
    with pytest.raises(FormatError, match="baseline"):
        read_kitti_calibration(path)
    path.write_text(KITTI_CALIB.replace("6.095593e+02 4.4", "six 4.4"))
    with pytest.raises(FormatError, match="P_rect_02"):
        read_kitti_calibration(path)


def _parse_ply(raw):
    """Header lines and the body bytes of a PLY file, split by hand."""
    header, body = raw.split(b"end_header\n", 1)
    return header.decode("ascii").splitlines(), body


def test_ply_bytes_hold_only_valid_points_with_colours_and_motion(tmp_path):
    points = np.arange(2 * 3 * 3, dtype=np.float64).reshape(2, 3, 3) / 4
    colors = np.linspace(0, 1, 18).reshape(2, 3, 3)
    motion = -points
    valid = np.array([[True, False, True], [False, False, True]])
    path = tmp_path / "cloud.ply"
    assert write_ply(path, points, colors, motion, valid) == 3
    header, body = _parse_ply(path.read_bytes())
    assert header == [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by pwoc3d_keras",
        "element vertex 3",
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "property float vx",
        "property float vy",
        "property float vz",
    ]
    record = struct.Struct("<3f3B3f")
    assert len(body) == 3 * record.size
    for i, (row, col) in enumerate([(0, 0), (0, 2), (1, 2)]):
        values = record.unpack_from(body, i * record.size)
        np.testing.assert_allclose(values[:3], points[row, col], rtol=1e-7)
        assert values[3:6] == tuple(int(round(255 * c)) for c in colors[row, col])
        np.testing.assert_allclose(values[6:], motion[row, col], rtol=1e-7)


def test_ply_without_extras_skips_non_finite_points(tmp_path):
    points = np.array([[0.0, 1.0, 2.0], [np.nan, 0.0, 1.0], [3.0, 4.0, 5.0]])
    path = tmp_path / "plain.ply"
    assert write_ply(path, points) == 2
    header, body = _parse_ply(path.read_bytes())
    assert "element vertex 2" in header and not any("red" in line for line in header)
    np.testing.assert_array_equal(np.frombuffer(body, dtype="<f4").reshape(2, 3), points[[0, 2]])


def test_ply_rejects_nan_marked_valid_and_bad_shapes(tmp_path):
    path = tmp_path / "bad.ply"
    with pytest.raises(ValueError, match="valid"):
        write_ply(path, np.full((2, 3), np.nan), valid=np.ones(2, bool))
    with pytest.raises(ValueError, match="colors"):
        write_ply(path, np.zeros((2, 3)), colors=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"points.*\(\.\.\., 3\)"):
        write_ply(path, np.zeros((2, 2)))
    assert not path.exists()
