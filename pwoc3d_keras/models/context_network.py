"""The context network that refines the level-2 estimate."""

import keras

from pwoc3d_keras.models.convolutions import conv, scaled
from pwoc3d_keras.models.precision import compute_dtype, sub_network

# (channels, dilation) of the dilated 3x3 convolutions.
LAYERS = ((128, 1), (128, 2), (128, 4), (96, 8), (64, 16), (32, 1))


def context_network(dtype_policy, input_channels, width=1.0):
    """Predict a residual for the level-2 estimate from a large receptive field.

    Input: (batch, h, w, input_channels), the concatenation [features (32
    times `width`), estimate (4)]. 3x3 convolutions with dilation 1, 2, 4, 8,
    16, 1 and 128, 128, 128, 96, 64, 32 channels (LeakyReLU; times `width`,
    see `PWOC3DConfig.width`), then a linear 3x3 convolution to 4 channels.
    Output: (batch, h, w, 4), the residual; refined = estimate + residual.
    Input and output are in the compute dtype of `dtype_policy`.
    """
    name = "context_network"
    # Under its own name: see `sub_network`.
    with keras.name_scope(name):
        inputs = keras.Input(shape=(None, None, input_channels), name="features_and_estimate",
                             dtype=compute_dtype(dtype_policy))
        x = inputs
        for index, (filters, dilation) in enumerate(LAYERS, start=1):
            x = conv(scaled(filters, width), f"conv{index}", dtype_policy, dilation_rate=dilation)(x)
        residual = conv(4, f"conv{len(LAYERS) + 1}", dtype_policy, activation=None)(x)
        return sub_network(inputs, residual, name, dtype_policy)
