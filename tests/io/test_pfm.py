"""Tests of `pwoc3d_keras/io/pfm.py` against bytes built from the PFM description."""

import struct

import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.pfm import read_pfm, write_pfm


def _pfm_bytes(header, rows_bottom_up, endian="<"):
    values = [v for row in rows_bottom_up for v in row]
    return header + struct.pack(f"{endian}{len(values)}f", *values)


def test_grey_little_endian_rows_flipped(tmp_path):
    # Stored bottom-up: the first stored row is the image's last row.
    path = tmp_path / "a.pfm"
    path.write_bytes(_pfm_bytes(b"Pf\n3 2\n-1.0\n", [[1, 2, 3], [4, 5, 6]]))
    image = read_pfm(path)
    assert image.dtype == np.float32 and image.shape == (2, 3)
    np.testing.assert_array_equal(image, [[4, 5, 6], [1, 2, 3]])


def test_colour_big_endian_scale_not_applied(tmp_path):
    # Positive scale = big-endian; its magnitude (2.5) must not touch the data.
    rows = [[1, 2, 3, 4, 5, 6], [7, 8, 9, 10, 11, 12]]
    path = tmp_path / "b.pfm"
    path.write_bytes(_pfm_bytes(b"PF\n2 2\n2.5\n", rows, endian=">"))
    image = read_pfm(path)
    assert image.shape == (2, 2, 3)
    np.testing.assert_array_equal(image[0, 1], [10, 11, 12])
    np.testing.assert_array_equal(image[1, 0], [1, 2, 3])


def test_header_with_any_whitespace(tmp_path):
    path = tmp_path / "c.pfm"
    path.write_bytes(_pfm_bytes(b"Pf 1\t1\r\n-1 ", [[7.5]]))
    np.testing.assert_array_equal(read_pfm(path), [[7.5]])


def test_data_starting_with_a_whitespace_byte(tmp_path):
    # 0x20 as the first data byte must not be eaten as header whitespace.
    value = struct.unpack("<f", b"\x20\x00\x80\x3f")[0]
    path = tmp_path / "d.pfm"
    path.write_bytes(_pfm_bytes(b"Pf\n1 1\n-1\n", [[value]]))
    assert read_pfm(path)[0, 0] == np.float32(value)


def test_write_matches_hand_built_bytes(tmp_path):
    path = tmp_path / "e.pfm"
    write_pfm(path, np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert path.read_bytes() == _pfm_bytes(b"Pf\n2 2\n-1\n", [[3, 4], [1, 2]])


def test_write_colour_round_trip(tmp_path):
    image = np.random.default_rng(0).normal(size=(3, 4, 3)).astype(np.float32)
    path = tmp_path / "f.pfm"
    write_pfm(path, image)
    assert path.read_bytes().startswith(b"PF\n4 3\n-1\n")
    np.testing.assert_array_equal(read_pfm(path), image)


def test_truncated_names_byte_counts(tmp_path):
    path = tmp_path / "short.pfm"
    path.write_bytes(b"Pf\n2 2\n-1\n" + bytes(12))
    with pytest.raises(FormatError, match=r"short\.pfm.*truncated.*expected 16.*got 12"):
        read_pfm(path)


def test_bad_magic(tmp_path):
    path = tmp_path / "bad.pfm"
    path.write_bytes(b"P6\n1 1\n255\n\x00\x00\x00")
    with pytest.raises(FormatError, match=r"bad\.pfm.*header"):
        read_pfm(path)


def test_zero_scale_is_rejected(tmp_path):
    path = tmp_path / "zero.pfm"
    path.write_bytes(b"Pf\n1 1\n0\n" + bytes(4))
    with pytest.raises(FormatError, match=r"zero\.pfm.*scale=0"):
        read_pfm(path)


def test_write_rejects_two_channels(tmp_path):
    with pytest.raises(FormatError, match=r"g\.pfm.*\(2, 2, 2\)"):
        write_pfm(tmp_path / "g.pfm", np.zeros((2, 2, 2), np.float32))
    assert list(tmp_path.iterdir()) == []
