"""The convolution blocks every PWOC-3D sub-network is made of."""

import keras


@keras.saving.register_keras_serializable(package="pwoc3d")
def leaky_relu(x):
    """LeakyReLU with slope 0.1, the activation of the whole network."""
    return keras.ops.leaky_relu(x, negative_slope=0.1)


def conv(filters, name, kernel_size=3, strides=1, dilation_rate=1, activation=leaky_relu):
    """A 'same'-padded convolution with the authors' orthogonal initialisation."""
    return keras.layers.Conv2D(
        filters,
        kernel_size,
        strides=strides,
        padding="same",
        dilation_rate=dilation_rate,
        activation=activation,
        kernel_initializer="orthogonal",
        name=name,
    )


def upconv(filters, name, activation=leaky_relu):
    """A 4x4, stride-2 transposed convolution: doubles height and width."""
    return keras.layers.Conv2DTranspose(
        filters,
        4,
        strides=2,
        padding="same",
        activation=activation,
        kernel_initializer="orthogonal",
        name=name,
    )
