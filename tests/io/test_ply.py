"""PLY point clouds: the bytes parsed by hand."""

import struct

import numpy as np
import pytest

from pwoc3d_keras.io.ply import write_ply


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
