"""Image files through OpenCV, returned and accepted in RGB order.

OpenCV decodes colour to BGR(A) order; every function here hides that, except
`read_unchanged` and `write_encoded`, the raw helpers that the PNG-based
formats (`kitti_png.py`) build on.
"""

import errno
import os

import cv2
import numpy as np

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open

_FULL_SCALE = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


def read_unchanged(path):
    """Decode an image file as stored: `(height, width)` or `(height, width, channels)`, BGR(A) order.

    Raises `FileNotFoundError` if `path` does not exist, `FormatError` if
    OpenCV cannot decode it.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, "no such image file", path)
    image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FormatError(f"{path}: not an image OpenCV can decode")
    return image


def write_encoded(path, array, extension):
    """Encode `array` (OpenCV's channel order) as `extension` (".png", ".jpg") and write it atomically.

    Encoding happens in memory first, so the format follows `extension`, not
    the name of `path`, and a failed encode leaves no file behind.
    """
    failure = f"{path}: cannot encode a {array.dtype} {array.shape} image as {extension!r}"
    try:
        ok, encoded = cv2.imencode(extension, array)
    except cv2.error as error:
        raise FormatError(f"{failure}: {error}") from None
    if not ok:
        raise FormatError(failure)
    with atomic_open(os.fspath(path), "wb") as f:
        f.write(encoded.tobytes())


def read_image(path):
    """Read an image as float32 RGB `(height, width, 3)` in [0, 1].

    8-bit samples are divided by 255, 16-bit by 65535; greyscale is replicated
    to three channels and alpha is dropped.
    """
    image = read_unchanged(path)
    scale = _FULL_SCALE.get(image.dtype)
    if scale is None:
        raise FormatError(f"{path}: unsupported sample type {image.dtype}, expected 8 or 16 bit")
    if image.ndim == 2:
        image = image[..., None]
    channels = image.shape[2]
    if channels == 1:
        rgb = np.repeat(image, 3, axis=2)
    elif channels in (3, 4):
        rgb = image[..., 2::-1]
    else:
        raise FormatError(f"{path}: unsupported channel count {channels}")
    return rgb.astype(np.float32) / np.float32(scale)


def write_image(path, image):
    """Write an RGB `(height, width, 3)` or grey `(height, width)` image; the suffix of `path` picks the format.

    `image` is uint8, or floating point in [0, 1], which is clipped and stored
    as round(x * 255).
    """
    image = np.asarray(image)
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)) or 0 in image.shape:
        raise FormatError(
            f"{path}: expected an image of shape (height, width, 3) or (height, width), got {image.shape}"
        )
    if np.issubdtype(image.dtype, np.floating):
        if not np.all(np.isfinite(image)):
            raise FormatError(f"{path}: image has non-finite values")
        image = np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise FormatError(f"{path}: expected a uint8 or floating-point image, got dtype {image.dtype}")
    extension = os.path.splitext(os.fspath(path))[1]
    if not extension:
        raise FormatError(f"{path}: no suffix to choose the image format from")
    write_encoded(path, image[..., ::-1] if image.ndim == 3 else image, extension)
