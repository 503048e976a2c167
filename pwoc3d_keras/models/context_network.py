"""The context network that refines the level-2 estimate."""

import keras

from pwoc3d_keras.models.convolutions import conv

# (channels, dilation) of the dilated 3x3 convolutions.
LAYERS = ((128, 1), (128, 2), (128, 4), (96, 8), (64, 16), (32, 1))


def context_network():
    """Predict a residual for the level-2 estimate from a large receptive field.

    Input: (batch, h, w, 36), the concatenation [features (32), estimate (4)].
    3x3 convolutions with dilation 1, 2, 4, 8, 16, 1 and 128, 128, 128, 96, 64,
    32 channels (LeakyReLU), then a linear 3x3 convolution to 4 channels.
    Output: (batch, h, w, 4), the residual; refined = estimate + residual.
    """
    inputs = keras.Input(shape=(None, None, 36), name="features_and_estimate")
    x = inputs
    for index, (filters, dilation) in enumerate(LAYERS, start=1):
        x = conv(filters, f"conv{index}", dilation_rate=dilation)(x)
    residual = conv(4, f"conv{len(LAYERS) + 1}", activation=None)(x)
    return keras.Model(inputs, residual, name="context_network")
