"""Bilinear backward warping, and the three warps of PWOC-3D built on it."""

import keras
from keras import ops

from pwoc3d_keras.constants import ESTIMATE_SCALE


def bilinear_warp(image, dx, dy):
    """Sample `image` at `(x + dx, y + dy)` with bilinear interpolation.

    Positions outside the map are clamped to the border (edge replicate, the
    behaviour of `tfa.image.dense_image_warp` in the authors' code and of
    `cv2.remap` with `BORDER_REPLICATE`):

        out[b, y, x] = lerp_y(lerp_x(image[b, y0, x0], image[b, y0, x1]),
                              lerp_x(image[b, y1, x0], image[b, y1, x1]))

    with `x' = clip(x + dx, 0, W - 1)`, `x0 = clip(floor(x'), 0, W - 2)`,
    `x1 = min(x0 + 1, W - 1)` and weight `x' - x0` (likewise for y). Clamping
    the coordinate rather than the neighbours makes the gradient with respect
    to the displacement zero outside the map, as in the authors' code.

    Args:
        image: (batch, height, width, channels).
        dx, dy: (batch, height, width) displacements in pixels.

    Returns:
        (batch, height, width, channels), the warped image.
    """
    shape = ops.shape(image)
    batch, height, width, channels = shape[0], shape[1], shape[2], shape[3]
    dtype = image.dtype
    x = ops.cast(ops.arange(width), dtype)[None, None, :] + ops.cast(dx, dtype)
    y = ops.cast(ops.arange(height), dtype)[None, :, None] + ops.cast(dy, dtype)
    x = ops.clip(x, 0.0, ops.cast(width - 1, dtype))
    y = ops.clip(y, 0.0, ops.cast(height - 1, dtype))
    x0 = ops.clip(ops.floor(x), 0.0, ops.cast(ops.maximum(width - 2, 0), dtype))
    y0 = ops.clip(ops.floor(y), 0.0, ops.cast(ops.maximum(height - 2, 0), dtype))
    wx = ops.expand_dims(x - x0, -1)
    wy = ops.expand_dims(y - y0, -1)

    x0 = ops.cast(x0, "int32")
    y0 = ops.cast(y0, "int32")
    x1 = ops.minimum(x0 + 1, width - 1)
    y1 = ops.minimum(y0 + 1, height - 1)

    # One flat gather per corner: indices into the (batch * height * width)
    # rows of the image, so that every backend runs a plain `take`.
    flat = ops.reshape(image, (-1, channels))
    base = (ops.arange(batch, dtype="int32") * (height * width))[:, None, None]

    def corner(yi, xi):
        return ops.take(flat, base + yi * width + xi, axis=0)

    # Each corner gathered once: eager PyTorch does not merge repeated gathers.
    top_left, bottom_left = corner(y0, x0), corner(y1, x0)
    top = top_left + wx * (corner(y0, x1) - top_left)
    bottom = bottom_left + wx * (corner(y1, x1) - bottom_left)
    return top + wy * (bottom - top)


WARP_MODES = ("disparity", "flow", "cross")


def warp_displacement(estimate, mode, level):
    """The displacement `(dx, dy)` of one warp mode, in the pixels of pyramid `level`.

    `estimate` (batch, height, width, 4) holds u, v, d0, d1 in
    (full-resolution pixels) / 20; at level `l` they are scaled by 20 / 2**l
    (level 0: full resolution). The modes, as `SceneFlowWarp` samples:

        "disparity" (right t):   (-d0,      0)
        "flow"      (left t+1):  (u,        v)
        "cross"     (right t+1): (u - d1,   v)

    Returns two (batch, height, width) tensors.
    """
    if mode not in WARP_MODES:
        raise ValueError(f"mode must be one of {WARP_MODES}, got {mode!r}")
    scale = ESTIMATE_SCALE / 2.0**level
    u, v, d0, d1 = (estimate[..., i] * scale for i in range(4))
    if mode == "disparity":
        return -d0, ops.zeros_like(d0)
    if mode == "flow":
        return u, v
    return u - d1, v


@keras.saving.register_keras_serializable(package="pwoc3d")
class SceneFlowWarp(keras.layers.Layer):
    """Warp one image's features towards left t with a scene-flow estimate.

    The estimate `s = (u, v, d0, d1)` is in (full-resolution pixels) / 20;
    at pyramid level `l` it is scaled by `20 / 2**l` to the level's pixels.
    Each mode samples the features at (x, y) + `warp_displacement`:

        "disparity" (right t,   1D):    (x - d0,      y)
        "flow"      (left t+1,  2D):    (x + u,       y + v)
        "cross"     (right t+1, cross): (x + u - d1,  y + v)

    Inputs: `[features, estimate]`, features (batch, height, width, channels),
    estimate (batch, height, width, 4). Output: like features, float32.

    Float32 under every network dtype policy (unless `dtype` is given): the
    sampling positions need sub-pixel steps, and bfloat16's spacing is 2 px
    at x in [256, 512) (float16's 0.25 px).
    """

    def __init__(self, mode, level, **kwargs):
        super().__init__(**{"dtype": "float32", **kwargs})
        if mode not in WARP_MODES:
            raise ValueError(f"mode must be one of {WARP_MODES}, got {mode!r}")
        self.mode = mode
        self.level = int(level)

    def call(self, inputs):
        features, estimate = inputs
        return bilinear_warp(features, *warp_displacement(estimate, self.mode, self.level))

    def compute_output_shape(self, input_shape):
        return tuple(input_shape[0])

    def get_config(self):
        return {**super().get_config(), "mode": self.mode, "level": self.level}
