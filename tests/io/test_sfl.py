"""Tests of `pwoc3d_keras/io/sfl.py` against bytes built from the published `.sfl` layout."""

import struct

import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.sfl import read_sfl, sfl_valid, write_sfl


def _sfl_bytes(width, height, values):
    return struct.pack("<fii", 202021.25, width, height) + struct.pack(f"<{len(values)}f", *values)


def test_read_hand_built_file(tmp_path):
    # 2 wide, 1 high, channels interleaved per pixel: u, v, d0, d1.
    path = tmp_path / "a.sfl"
    path.write_bytes(_sfl_bytes(2, 1, [1, 2, 3, 4, 5, 6, 7, 8]))
    scene_flow = read_sfl(path)
    assert scene_flow.dtype == np.float32 and scene_flow.shape == (1, 2, 4)
    np.testing.assert_array_equal(scene_flow[0, 1], [5, 6, 7, 8])


def test_rows_are_row_major(tmp_path):
    values = [float(i) for i in range(1 * 2 * 4)]
    path = tmp_path / "rows.sfl"
    path.write_bytes(_sfl_bytes(1, 2, values))
    np.testing.assert_array_equal(read_sfl(path)[1, 0], [4, 5, 6, 7])


def test_write_matches_hand_built_bytes(tmp_path):
    scene_flow = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4) - 5
    path = tmp_path / "b.sfl"
    write_sfl(path, scene_flow)
    assert path.read_bytes() == _sfl_bytes(3, 2, scene_flow.ravel().tolist())


def test_flo_file_is_rejected_as_a_flo(tmp_path):
    path = tmp_path / "two_channels.sfl"
    path.write_bytes(_sfl_bytes(2, 2, [0.0] * 8))
    with pytest.raises(FormatError, match=r"two_channels\.sfl: holds 2 channels, a \.flo \(u, v\), not a \.sfl"):
        read_sfl(path)


def test_a_short_file_is_still_truncated(tmp_path):
    path = tmp_path / "short.sfl"
    path.write_bytes(_sfl_bytes(2, 2, [0.0] * 10))
    with pytest.raises(FormatError, match=r"short\.sfl: truncated: expected 64.*got 40"):
        read_sfl(path)


def test_write_rejects_wrong_shape(tmp_path):
    with pytest.raises(FormatError, match=r"\(3, 3\)"):
        write_sfl(tmp_path / "c.sfl", np.zeros((3, 3), np.float32))


def test_valid_rules():
    scene_flow = np.array(
        [[[1.0, 2.0, 3.0, 4.0], [2e9, 0.0, 0.0, -1.0], [0.0, -2e9, np.nan, np.inf], [1e9, 1e9, 1e-3, 5.0]]],
        dtype=np.float32,
    )
    expected = np.array(
        [[[1, 1, 1, 1], [0, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 1]]],
        dtype=np.float32,
    )
    valid = sfl_valid(scene_flow)
    assert valid.dtype == np.float32
    np.testing.assert_array_equal(valid, expected)


def test_valid_treats_nan_flow_as_unknown():
    scene_flow = np.array([[[np.nan, 0.0, 1.0, 1.0]]], dtype=np.float32)
    np.testing.assert_array_equal(sfl_valid(scene_flow), [[[0, 0, 1, 1]]])


def test_valid_rejects_wrong_shape():
    with pytest.raises(ValueError, match=r"\(2, 2, 2\)"):
        sfl_valid(np.zeros((2, 2, 2)))
