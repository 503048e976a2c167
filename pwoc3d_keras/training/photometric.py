"""Photometric terms of self-supervised training: image pyramids, the census distance, edge-aware smoothness.

Everything is `keras.ops` on (batch, height, width, channels) tensors, so
that the loss of `self_supervised.py` runs on every backend.
"""

import numpy as np
from keras import ops

from pwoc3d_keras.layers.preprocessing import network_size, resize_bilinear

# The census window is (2 * CENSUS_RADIUS + 1) pixels square (UnFlow's 7 x 7).
CENSUS_RADIUS = 3
# Soft sign of a neighbour's difference, d / sqrt(CENSUS_SOFTNESS + d^2), on 0..255 grey levels (UnFlow).
CENSUS_SOFTNESS = 0.81
# The per-neighbour distance of two soft signs, e^2 / (CENSUS_ROBUSTNESS + e^2) (UnFlow).
CENSUS_ROBUSTNESS = 0.1
# Edge-aware smoothness: weight exp(-EDGE_SHARPNESS * |image gradient|), images in [0, 1].
EDGE_SHARPNESS = 10.0
_GREY = (0.299, 0.587, 0.114)


def level_image(images, level):
    """`images` (batch, H, W, 3) as the network sees them at pyramid `level`: (batch, h64 / 2**l, w64 / 2**l, 3).

    The network resizes its input to `network_size(H, W)` (multiples of 64);
    level `l` is that image averaged over 2**l x 2**l blocks. Level 0 is the
    resized image itself.
    """
    shape = ops.shape(images)
    size = network_size(shape[1], shape[2])
    static = tuple(images.shape[1:3])
    if None in static or static != size:
        images = resize_bilinear(images, size)
    if level == 0:
        return images
    factor = 2**level
    return ops.average_pool(images, factor, strides=factor, padding="valid")


def census_transform(images):
    """Soft ternary census signature of every pixel: (batch, height, width, (2r + 1)^2).

    With g the grey level on a 0..255 scale, for every neighbour p of pixel x in
    the (2r + 1)^2 window (r = `CENSUS_RADIUS`; outside the image g = 0):

        t_p(x) = (g(p) - g(x)) / sqrt(0.81 + (g(p) - g(x))^2)

    A sign of each neighbour's difference: unchanged by a gain or an offset of
    the image, which is why it suits frames whose exposure differs. Outside
    the image every signature is close to -1, so the border adds little to a
    distance (and zero padding works at the coarsest levels, which are
    smaller than the window).
    """
    grey = ops.sum(images * ops.convert_to_tensor(_GREY, images.dtype), axis=-1, keepdims=True) * 255.0
    window = 2 * CENSUS_RADIUS + 1
    # One convolution with a one-hot kernel per window position gathers the neighbours.
    kernel = np.eye(window * window, dtype="float32").reshape(window, window, 1, window * window)
    neighbours = ops.conv(grey, ops.convert_to_tensor(kernel, grey.dtype), padding="same")
    difference = neighbours - grey
    return difference / ops.sqrt(CENSUS_SOFTNESS + ops.square(difference))


def census_distance(signature, other):
    """Robust distance of two census signatures (batch, height, width, n), in [0, 1): (batch, height, width).

        rho(x) = mean over the n neighbours of e_p^2 / (0.1 + e_p^2),   e_p = t_p(x) - t'_p(x)
    """
    squared = ops.square(signature - other)
    return ops.mean(squared / (CENSUS_ROBUSTNESS + squared), axis=-1)


def edge_aware_smoothness(field, image):
    """First-order smoothness of `field` (batch, h, w, c) except across the edges of `image` (batch, h, w, 3): (batch,).

        S = mean over pixels and channels of
            |d_x field| exp(-10 mean_c |d_x image|) + |d_y field| exp(-10 mean_c |d_y image|)

    (forward differences; an axis of one pixel adds 0). Motion and depth may
    jump where the image has an edge; elsewhere they are pulled smooth.
    """
    def term(axis):
        field_step = ops.abs(ops.diff(field, axis=axis))
        image_step = ops.mean(ops.abs(ops.diff(image, axis=axis)), axis=-1, keepdims=True)
        weighted = field_step * ops.exp(-EDGE_SHARPNESS * image_step)
        # A sum over at least one, not a mean: the coarsest level of a small crop is one pixel high.
        shape = ops.shape(weighted)
        count = ops.maximum(ops.cast(shape[1] * shape[2] * shape[3], weighted.dtype), 1.0)
        return ops.sum(weighted, axis=(1, 2, 3)) / count

    return term(2) + term(1)
