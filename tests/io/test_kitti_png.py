"""Tests of `pwoc3d_keras/io/kitti_png.py` against the KITTI 2015 devkit's published encoding.

Reader tests use PNGs assembled by hand with samples in file order (R, G, B),
so OpenCV's BGR convention cannot cancel out between the code and the test.
"""

import struct
import zlib

import cv2
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.kitti_png import (
    read_kitti_disparity,
    read_kitti_flow,
    write_kitti_disparity,
    write_kitti_flow,
)

GREY, RGB = 0, 2


def _png16_bytes(rows, colour_type):
    """A 16-bit PNG (filter 0 on every row) of `rows`: lists of samples in file order."""
    samples_per_pixel = {GREY: 1, RGB: 3}[colour_type]
    raw = b"".join(b"\x00" + struct.pack(f">{len(row)}H", *row) for row in rows)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", len(rows[0]) // samples_per_pixel, len(rows), 16, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def _raw_rgb(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[..., ::-1]


def test_read_disparity_hand_built(tmp_path):
    path = tmp_path / "d.png"
    path.write_bytes(_png16_bytes([[0, 256, 25600], [1, 65535, 12345]], GREY))
    disparity, valid = read_kitti_disparity(path)
    assert disparity.dtype == np.float32 and valid.dtype == bool
    np.testing.assert_array_equal(disparity, [[0, 1, 100], [1 / 256, 65535 / 256, 12345 / 256]])
    np.testing.assert_array_equal(valid, [[False, True, True], [True, True, True]])


def test_read_flow_hand_built_known_pixels(tmp_path):
    # Pixel 0: R = 2**15 + 96 -> u = 1.5, G = 2**15 - 128 -> v = -2, B = 1 valid.
    # Pixel 1: the extremes of the encoding. Pixel 2: B = 0, so invalid whatever R and G say.
    path = tmp_path / "f.png"
    path.write_bytes(_png16_bytes([[32864, 32640, 1, 0, 65535, 7, 40000, 1000, 0]], RGB))
    flow, valid = read_kitti_flow(path)
    assert flow.dtype == np.float32 and flow.shape == (1, 3, 2)
    np.testing.assert_array_equal(flow[0], [[1.5, -2.0], [-512.0, 32767 / 64], [0.0, 0.0]])
    np.testing.assert_array_equal(valid, [[True, True, False]])


def test_read_flow_written_by_opencv(tmp_path):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 65536, size=(4, 5, 3), dtype=np.uint16)
    rgb[..., 2] = rng.integers(0, 2, size=(4, 5))
    path = tmp_path / "cv.png"
    cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1]))
    flow, valid = read_kitti_flow(path)
    expected = (rgb[..., :2].astype(np.float64) - 2**15) / 64 * (rgb[..., 2:] > 0)
    np.testing.assert_array_equal(flow, expected)
    np.testing.assert_array_equal(valid, rgb[..., 2] > 0)


def test_write_disparity_encoding(tmp_path):
    disparity = np.array([[0.0, 1.0, 100.3, -2.0, 1e-4, 300.0, np.nan, 5.0]])
    valid = np.array([[True, True, True, True, True, True, True, False]])
    path = tmp_path / "w.png"
    write_kitti_disparity(path, disparity, valid)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    np.testing.assert_array_equal(raw, [[0, 256, 25677, 0, 1, 65535, 0, 0]])


def test_write_disparity_default_valid_round_trip(tmp_path):
    disparity = np.array([[0.0, 12.5], [-1.0, 3.0]], np.float32)
    path = tmp_path / "r.png"
    write_kitti_disparity(path, disparity)
    decoded, valid = read_kitti_disparity(path)
    np.testing.assert_array_equal(decoded, [[0, 12.5], [0, 3]])
    np.testing.assert_array_equal(valid, [[False, True], [False, True]])


def test_write_flow_encoding_in_rgb_order(tmp_path):
    flow = np.array([[[1.5, -2.0], [600.0, 0.0], [np.nan, 1.0], [3.0, 4.0]]])
    path = tmp_path / "w.png"
    write_kitti_flow(path, flow)
    raw = _raw_rgb(path)
    assert raw.dtype == np.uint16
    # 600 px cannot be encoded, so by default that pixel is invalid, like NaN; invalid pixels are all 0.
    np.testing.assert_array_equal(raw[0], [[32864, 32640, 1], [0, 0, 0], [0, 0, 0], [32960, 33024, 1]])


def test_write_flow_explicit_valid_clips(tmp_path):
    flow = np.array([[[600.0, -600.0], [np.inf, 0.0], [1.0, 1.0]]], np.float32)
    path = tmp_path / "c.png"
    write_kitti_flow(path, flow, valid=np.array([[True, True, False]]))
    np.testing.assert_array_equal(_raw_rgb(path)[0], [[65535, 0, 1], [0, 0, 0], [0, 0, 0]])


def test_write_flow_round_trip_within_quantisation(tmp_path):
    flow = np.random.default_rng(2).uniform(-500, 500, size=(6, 7, 2)).astype(np.float32)
    path = tmp_path / "q.png"
    write_kitti_flow(path, flow)
    decoded, valid = read_kitti_flow(path)
    assert valid.all()
    np.testing.assert_allclose(decoded, flow, rtol=0, atol=0.5 / 64 + 1e-4)


def test_read_8_bit_png_as_disparity_fails(tmp_path):
    path = tmp_path / "eight.png"
    cv2.imwrite(str(path), np.zeros((2, 2), np.uint8))
    with pytest.raises(FormatError, match=r"eight\.png.*uint8"):
        read_kitti_disparity(path)


def test_read_disparity_png_as_flow_fails(tmp_path):
    path = tmp_path / "grey.png"
    path.write_bytes(_png16_bytes([[1, 2]], GREY))
    with pytest.raises(FormatError, match=r"grey\.png.*3 channel"):
        read_kitti_flow(path)


def test_write_rejects_bad_shapes(tmp_path):
    with pytest.raises(FormatError, match=r"\(2, 2, 2\)"):
        write_kitti_disparity(tmp_path / "a.png", np.ones((2, 2, 2)))
    with pytest.raises(FormatError, match=r"\(2, 2, 3\)"):
        write_kitti_flow(tmp_path / "b.png", np.ones((2, 2, 3)))
    with pytest.raises(FormatError, match=r"\(3, 3\)"):
        write_kitti_flow(tmp_path / "c.png", np.ones((2, 2, 2)), valid=np.ones((3, 3), bool))
    assert list(tmp_path.iterdir()) == []
