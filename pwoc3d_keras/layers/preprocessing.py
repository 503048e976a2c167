"""Input preprocessing and output postprocessing of PWOC-3D, as layers."""

import keras
from keras import ops

from pwoc3d_keras.constants import ESTIMATE_SCALE, SIZE_MULTIPLE, network_side
from pwoc3d_keras.contract import IMAGE_KEYS


def network_size(height, width):
    """The size the network runs at: each side rounded to the nearest multiple of 64.

    Rounding is half-to-even (Python's `round` and `ops.round`, like the
    authors' `tf.round`), so 160 px becomes 128, not 192.
    """
    def fix(side):
        # Static sizes stay Python ints: JAX needs concrete shapes under jit.
        if isinstance(side, int):
            return network_side(side)
        return ops.cast(ops.round(ops.cast(side, "float32") / SIZE_MULTIPLE), "int32") * SIZE_MULTIPLE

    return fix(height), fix(width)


def _resize_axis(images, axis, out_size):
    """Half-pixel bilinear resampling of one spatial axis (see `resize_bilinear`)."""
    in_size = ops.shape(images)[axis]
    scale = ops.cast(in_size, "float32") / ops.cast(out_size, "float32")
    source = (ops.cast(ops.arange(out_size), "float32") + 0.5) * scale - 0.5
    source = ops.clip(source, 0.0, ops.cast(in_size - 1, "float32"))
    lower = ops.floor(source)
    weight = ops.cast(source - lower, images.dtype)
    lower = ops.cast(lower, "int32")
    upper = ops.minimum(lower + 1, in_size - 1)
    # Broadcast the weights over the axes after `axis`: (out, 1, 1) or (out, 1).
    weight = ops.reshape(weight, (-1,) + (1,) * (3 - axis))
    low, high = ops.take(images, lower, axis=axis), ops.take(images, upper, axis=axis)
    return low + weight * (high - low)


def resize_bilinear(images, size):
    """Resize (batch, height, width, channels) images bilinearly to `size` = (h, w).

    Half-pixel centres, no antialiasing, edge clamping: TF2's
    `tf.image.resize(method="bilinear")`, which the authors' code uses,

        source = (target + 0.5) * in_size / out_size - 0.5, clipped to [0, in_size - 1],

    interpolating along the width first, then the height. Written with
    `keras.ops.take` rather than `keras.ops.image.resize` because the latter
    rejects sizes that are tensors (dynamic shapes in a TensorFlow graph,
    as in a SavedModel with dynamic height and width).
    """
    height, width = size
    return _resize_axis(_resize_axis(images, 2, width), 1, height)


def check_images(images):
    """Raise a clear error for anything that is not four RGB images of one size.

    Sizes are checked where they are known (eager calls, JAX and PyTorch);
    inside a TensorFlow graph with dynamic sizes they cannot be.
    """
    if not isinstance(images, (list, tuple)) or len(images) != len(IMAGE_KEYS):
        count = len(images) if isinstance(images, (list, tuple)) else type(images).__name__
        raise ValueError(
            f"PWOC-3D takes exactly four images {IMAGE_KEYS}, got {count}"
        )
    shapes = [tuple(image.shape) for image in images]
    for key, shape in zip(IMAGE_KEYS, shapes):
        if len(shape) != 4 or shape[-1] != 3:
            raise ValueError(
                f"image {key!r} must have shape (batch, height, width, 3) (RGB), got {shape}"
            )
        for side, name in zip(shape[1:3], ("height", "width")):
            if isinstance(side, int) and side < SIZE_MULTIPLE:
                raise ValueError(
                    f"image {key!r} has {name} {side}, the network needs at least "
                    f"{SIZE_MULTIPLE} px on each side; got shape {shape}"
                )
    known = {shape[1:3] for shape in shapes if all(isinstance(s, int) for s in shape[1:3])}
    if len(known) > 1:
        raise ValueError(
            "the four images must have the same size, got "
            + ", ".join(f"{key}: {shape}" for key, shape in zip(IMAGE_KEYS, shapes))
        )


@keras.saving.register_keras_serializable(package="pwoc3d")
class Preprocessing(keras.layers.Layer):
    """Resize the four images to multiples of 64 and subtract the mean pixel.

        out_i = resize_bilinear(image_i, (round(H / 64) * 64, round(W / 64) * 64)) - mean_pixel

    Bilinear resizing uses half-pixel centres and no antialiasing (TF2's
    `image.resize` in the authors' code). `mean_pixel` is a non-trainable
    weight so that loading the authors' checkpoints sets it.

    Inputs: a list of four (batch, height, width, 3) RGB images in [0, 1].
    Outputs: a list of four (batch, h64, w64, 3) float32 images.

    Float32 under every network dtype policy (unless `dtype` is given): the
    resize's source positions reach 1242 px, where bfloat16's spacing is 8 px.
    """

    def __init__(self, mean_pixel=(0.0, 0.0, 0.0), **kwargs):
        super().__init__(**{"dtype": "float32", **kwargs})
        self.initial_mean_pixel = tuple(float(m) for m in mean_pixel)
        if len(self.initial_mean_pixel) != 3:
            raise ValueError(f"mean_pixel must have 3 values (RGB), got {mean_pixel!r}")

    def build(self, input_shape):
        self.mean_pixel = self.add_weight(
            name="mean_pixel",
            shape=(3,),
            initializer=keras.initializers.Constant(self.initial_mean_pixel),
            trainable=False,
        )

    def call(self, images):
        check_images(images)
        shape = ops.shape(images[0])
        size = network_size(shape[1], shape[2])
        return [
resize_bilinear(image, size) - self.mean_pixel
            for image in images
        ]

    def compute_output_shape(self, input_shape):
        return [(shape[0], None, None, 3) for shape in input_shape]

    def get_config(self):
        return {**super().get_config(), "mean_pixel": self.initial_mean_pixel}


@keras.saving.register_keras_serializable(package="pwoc3d")
class Postprocessing(keras.layers.Layer):
    """Resize the refined level-2 estimate to the input size and convert to pixels.

        out = resize_bilinear(estimate, (H, W)) * 20 [* (W / w64, H / h64, W / w64, W / w64)]

    The authors' code does not rescale the values for the rounding to
    multiples of 64 (on a 375x1242 KITTI frame the network runs at 384x1216
    and u, d0, d1 come out 2 % small); their weights were trained and
    evaluated that way, so it is the default. `rescale=True` multiplies the
    horizontal quantities (u, d0, d1) by W / w64 and v by H / h64, which is the
    geometrically correct output for sizes that are not multiples of 64.

    Inputs: `[estimate, reference]`, estimate (batch, h, w, 4) in pixels / 20,
    reference any (batch, H, W, channels) tensor of the output size.
    Output: (batch, H, W, 4) u, v, d0, d1 in pixels, float32.

    Float32 under every network dtype policy (unless `dtype` is given): the
    resize's positions span the input size, and the output is the model's.
    """

    def __init__(self, rescale=False, **kwargs):
        super().__init__(**{"dtype": "float32", **kwargs})
        self.rescale = bool(rescale)

    def call(self, inputs):
        estimate, reference = inputs
        out_shape = ops.shape(reference)
        height, width = out_shape[1], out_shape[2]
        resized = resize_bilinear(estimate, (height, width))
        scale = ESTIMATE_SCALE
        if self.rescale:
            in_shape = ops.shape(estimate)
            # The estimate is at 1/4 of the network size (pyramid level 2).
            sx = ops.cast(width, "float32") / ops.cast(in_shape[2] * 4, "float32")
            sy = ops.cast(height, "float32") / ops.cast(in_shape[1] * 4, "float32")
            scale = ops.stack([sx, sy, sx, sx]) * ESTIMATE_SCALE
        return resized * scale

    def compute_output_shape(self, input_shape):
        estimate_shape, reference_shape = input_shape
        return tuple(reference_shape[:3]) + (estimate_shape[-1],)

    def get_config(self):
        return {**super().get_config(), "rescale": self.rescale}
