"""KITTI calibration files: the devkit's layout written by hand, read back."""

import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.kitti_calibration import read_kitti_calibration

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
