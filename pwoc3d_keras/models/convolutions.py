"""The convolution blocks every PWOC-3D sub-network is made of."""

import contextlib
import contextvars
import math

import keras

NEGATIVE_SLOPE = 0.1
# Orthogonal kernels keep the mean square of a layer's input, and LeakyReLU
# then keeps (1 + slope^2) / 2 of it; this gain undoes that loss (He et al.'s
# argument for ReLU networks). The authors' gain of 1 shrinks the features
# by 1.4x per layer: conv6b starts 60x smaller than the image, and the cost
# volumes, products of two features, 3,600x smaller. Initialisation only:
# loaded weights replace it.
LEAKY_RELU_GAIN = math.sqrt(2.0 / (1.0 + NEGATIVE_SLOPE**2))


@keras.saving.register_keras_serializable(package="pwoc3d")
def leaky_relu(x):
    """LeakyReLU with slope 0.1, the activation of the whole network."""
    return keras.ops.leaky_relu(x, negative_slope=NEGATIVE_SLOPE)


_PLACEHOLDER_KERNELS = contextvars.ContextVar("placeholder_kernels", default=False)


@contextlib.contextmanager
def placeholder_kernels():
    """Build networks whose default kernels are zeros, for weights that are assigned right after.

    An orthogonal kernel is drawn through a QR decomposition, which eager JAX
    compiles anew for every kernel shape: building the full network took 31 s
    under JAX (2 s under TensorFlow) for values that a weights file then
    replaces. The loaders of `pwoc3d_keras.models.loading` build under this
    and then fill every variable, and fail when a file lacks one, so no
    placeholder outlives a load. A network built here reports `Zeros` as the
    kernel initializer of those convolutions; the model's own config
    (`PWOC3DConfig`) holds no initializer, so its saved files do not change.
    """
    token = _PLACEHOLDER_KERNELS.set(True)
    try:
        yield
    finally:
        _PLACEHOLDER_KERNELS.reset(token)


def _orthogonal(activation):
    """Orthogonal kernels as the authors', with `LEAKY_RELU_GAIN` before a LeakyReLU; zeros under `placeholder_kernels`."""
    if _PLACEHOLDER_KERNELS.get():
        return keras.initializers.Zeros()
    return keras.initializers.Orthogonal(gain=LEAKY_RELU_GAIN if activation is leaky_relu else 1.0)


@keras.saving.register_keras_serializable(package="pwoc3d")
class BilinearUpsampling(keras.initializers.Initializer):
    """Kernel of a 4x4 stride-2 transposed convolution that upsamples bilinearly.

    Each output channel copies its own input channel (the kernel is diagonal
    in the channels) through the separable filter `[1, 3, 3, 1] / 4` per axis,
    which, with 'same' padding, is bilinear interpolation with half-pixel
    centres: out[2i] = (in[i - 1] + 3 in[i]) / 4, out[2i + 1] = (3 in[i] + in[i + 1]) / 4.

    Shape: (4, 4, channels, channels), Keras' (height, width, out, in) layout.
    """

    def __call__(self, shape, dtype=None):
        if len(shape) != 4 or shape[:2] != (4, 4) or shape[2] != shape[3]:
            raise ValueError(f"BilinearUpsampling needs a (4, 4, C, C) kernel; got shape {tuple(shape)}")
        taps = keras.ops.convert_to_tensor([0.25, 0.75, 0.75, 0.25], dtype=dtype)
        spatial = taps[:, None] * taps[None, :]
        return spatial[:, :, None, None] * keras.ops.eye(shape[2], dtype=dtype)[None, None]


@keras.saving.register_keras_serializable(package="pwoc3d")
class SingleFilterConv2D(keras.layers.Conv2D):
    """A one-filter `Conv2D` that PyTorch on the CPU can also train.

    Keras hands PyTorch the (k, k, C, 1) kernel permuted to (1, C, k, k), a
    view whose strides PyTorch reads as channels-last. Its CPU backward for a
    single output channel (`slow_conv2d`) then stops with "grad_weight must be
    contiguous", so a full model could not be trained under that backend.
    There the kernel is convolved beside a zero second filter and the second
    output channel dropped: the same numbers and gradients, and the two-filter
    kernel is a new tensor in the layout PyTorch wants. Other backends run the
    plain convolution.

    Shapes: inputs (batch, height, width, C) -> outputs (batch, height, width, 1).
    """

    def convolution_op(self, inputs, kernel):
        if keras.backend.backend() != "torch":
            return super().convolution_op(inputs, kernel)
        with_zero_filter = keras.ops.concatenate([kernel, keras.ops.zeros_like(kernel)], axis=-1)
        return super().convolution_op(inputs, with_zero_filter)[..., :1]


def scaled(channels, width):
    """`channels` of a hidden convolution in a network of `width` (see `PWOC3DConfig.width`)."""
    return max(1, round(channels * width))


def conv(filters, name, dtype_policy, kernel_size=3, strides=1, dilation_rate=1, activation=leaky_relu,
         kernel_initializer=None, bias_initializer="zeros"):
    """A 'same'-padded convolution computing in `dtype_policy`, orthogonal kernel and zero bias unless told otherwise."""
    layer_class = SingleFilterConv2D if filters == 1 else keras.layers.Conv2D
    return layer_class(
        filters,
        kernel_size,
        strides=strides,
        padding="same",
        dilation_rate=dilation_rate,
        activation=activation,
        kernel_initializer=kernel_initializer or _orthogonal(activation),
        bias_initializer=bias_initializer,
        name=name,
        dtype=dtype_policy,
    )


def upconv(filters, name, dtype_policy, activation=leaky_relu, kernel_initializer=None):
    """A 4x4, stride-2 transposed convolution: doubles height and width, computing in `dtype_policy`.

    `kernel_initializer` defaults to the orthogonal one of `conv`.
    """
    return keras.layers.Conv2DTranspose(
        filters,
        4,
        strides=2,
        padding="same",
        activation=activation,
        kernel_initializer=kernel_initializer or _orthogonal(activation),
        name=name,
        dtype=dtype_policy,
    )
