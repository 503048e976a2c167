"""Tests of `pwoc3d_keras/io/images.py` against PNG files assembled by hand in RGB file order."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.images import read_image, write_image
from recipe import RECIPE

GREY, RGB, RGBA = 0, 2, 6


def _png_bytes(rows, colour_type, bit_depth=8):
    """A PNG (filter 0 on every row) of `rows`: lists of samples in file order (R, G, B, A)."""
    samples_per_pixel = {GREY: 1, RGB: 3, RGBA: 4}[colour_type]
    code = "H" if bit_depth == 16 else "B"
    raw = b"".join(b"\x00" + struct.pack(f">{len(row)}{code}", *row) for row in rows)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", len(rows[0]) // samples_per_pixel, len(rows), bit_depth, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def test_png_helper_is_valid_for_opencv():
    decoded = cv2.imdecode(np.frombuffer(_png_bytes([[7, 9]], GREY), np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded, [[7, 9]])


def test_read_8_bit_rgb_in_rgb_order(tmp_path):
    path = tmp_path / "a.png"
    path.write_bytes(_png_bytes([[255, 0, 0, 0, 51, 255]], RGB))
    image = read_image(path)
    assert image.dtype == np.float32 and image.shape == (1, 2, 3)
    np.testing.assert_allclose(image, [[[1, 0, 0], [0, 0.2, 1]]], rtol=0, atol=1e-7)


def test_read_16_bit_divides_by_65535(tmp_path):
    path = tmp_path / "b.png"
    path.write_bytes(_png_bytes([[65535, 0, 32768]], RGB, bit_depth=16))
    np.testing.assert_allclose(read_image(path), [[[1, 0, 32768 / 65535]]], rtol=1e-6)


def test_read_grey_replicated(tmp_path):
    path = tmp_path / "c.png"
    path.write_bytes(_png_bytes([[51], [102]], GREY))
    np.testing.assert_allclose(read_image(path), [[[0.2] * 3], [[0.4] * 3]], rtol=1e-6)


def test_read_alpha_dropped(tmp_path):
    path = tmp_path / "d.png"
    path.write_bytes(_png_bytes([[255, 0, 51, 7]], RGBA))
    np.testing.assert_allclose(read_image(path), [[[1, 0, 0.2]]], rtol=1e-6)


def test_missing_file_names_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.png"):
        read_image(tmp_path / "nothere.png")


def test_not_an_image_names_path(tmp_path):
    path = tmp_path / "text.png"
    path.write_text("not a picture")
    with pytest.raises(FormatError, match=r"text\.png"):
        read_image(path)


def test_recipe_fixture_reads():
    image = read_image(RECIPE / "inputs" / "scene200x333" / "left_t0.png")
    assert image.shape == (200, 333, 3) and image.dtype == np.float32
    assert 0.0 <= image.min() and image.max() <= 1.0


def test_write_uint8_rgb_reads_back_as_rgb(tmp_path):
    # read_image is checked above against hand-built bytes, so it is a fair judge of the writer.
    image = np.array([[[255, 0, 0], [0, 51, 255]]], dtype=np.uint8)
    path = tmp_path / "e.png"
    write_image(path, image)
    np.testing.assert_allclose(read_image(path), image / 255.0, atol=1e-7)
    assert cv2.imread(str(path))[0, 0].tolist() == [0, 0, 255]


def test_write_float_rounds_and_clips(tmp_path):
    path = tmp_path / "f.png"
    write_image(path, np.array([[0.2, -1.0, 2.0, 0.499]]))
    np.testing.assert_array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), [[51, 0, 255, 127]])


def test_write_jpeg_by_suffix(tmp_path):
    path = tmp_path / "g.jpg"
    write_image(path, np.full((8, 8, 3), [0.8, 0.2, 0.4], np.float32))
    assert path.read_bytes()[:2] == b"\xff\xd8"
    np.testing.assert_allclose(read_image(path)[4, 4], [0.8, 0.2, 0.4], atol=0.03)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((2, 2, 4), np.uint8), r"\(2, 2, 4\)"),
        (np.zeros((2, 2, 3), np.uint16), "uint16"),
        (np.full((2, 2), np.nan), "non-finite"),
    ],
)
def test_write_rejects_bad_arrays(tmp_path, image, message):
    with pytest.raises(FormatError, match=message):
        write_image(tmp_path / "h.png", image)
    assert list(tmp_path.iterdir()) == []


def test_write_unknown_suffix_leaves_nothing(tmp_path):
    with pytest.raises(FormatError, match=r"i\.xyz"):
        write_image(tmp_path / "i.xyz", np.zeros((2, 2), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_write_without_suffix_is_rejected(tmp_path):
    with pytest.raises(FormatError, match="no suffix"):
        write_image(tmp_path / "plain", np.zeros((2, 2), np.uint8))
