"""Tests of `pwoc3d_keras/io/flo.py` against bytes built from the Middlebury description."""

import struct

import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.flo import read_flo, write_flo


def _flo_bytes(width, height, values):
    return b"PIEH" + struct.pack("<ii", width, height) + struct.pack(f"<{len(values)}f", *values)


def test_tag_is_the_float_202021_25():
    assert struct.pack("<f", 202021.25) == b"PIEH"


def test_read_hand_built_file(tmp_path):
    # 3 wide, 2 high: pixel (row r, column c) holds u = 10r + c, v = -(10r + c).
    values = []
    for r in range(2):
        for c in range(3):
            values += [10 * r + c, -(10 * r + c)]
    path = tmp_path / "a.flo"
    path.write_bytes(_flo_bytes(3, 2, values))
    flow = read_flo(path)
    assert flow.dtype == np.float32 and flow.shape == (2, 3, 2)
    assert flow[1, 2, 0] == 12 and flow[1, 2, 1] == -12
    assert flow[0, 1, 0] == 1


def test_write_matches_hand_built_bytes(tmp_path):
    flow = np.array([[[1.5, -2.0], [3.25, 4.0]]], dtype=np.float64)
    path = tmp_path / "b.flo"
    write_flo(path, flow)
    assert path.read_bytes() == _flo_bytes(2, 1, [1.5, -2.0, 3.25, 4.0])


def test_bad_magic(tmp_path):
    path = tmp_path / "bad.flo"
    path.write_bytes(b"XXXX" + struct.pack("<ii", 1, 1) + struct.pack("<2f", 0, 0))
    with pytest.raises(FormatError, match=r"bad\.flo.*magic"):
        read_flo(path)


def test_truncated_names_byte_counts(tmp_path):
    path = tmp_path / "short.flo"
    path.write_bytes(_flo_bytes(2, 2, [0.0] * 7))
    with pytest.raises(FormatError, match=r"short\.flo.*truncated.*expected 32.*got 28"):
        read_flo(path)


def test_truncated_header(tmp_path):
    path = tmp_path / "tiny.flo"
    path.write_bytes(b"PIEH\x01")
    with pytest.raises(FormatError, match=r"tiny\.flo.*expected 12.*got 5"):
        read_flo(path)


def test_write_rejects_wrong_shape_and_leaves_nothing(tmp_path):
    path = tmp_path / "c.flo"
    with pytest.raises(FormatError, match=r"c\.flo.*\(4, 5, 3\)"):
        write_flo(path, np.zeros((4, 5, 3), np.float32))
    assert list(tmp_path.iterdir()) == []


def test_write_rejects_integer_dtype(tmp_path):
    with pytest.raises(FormatError, match="int64"):
        write_flo(tmp_path / "d.flo", np.zeros((1, 1, 2), np.int64))
