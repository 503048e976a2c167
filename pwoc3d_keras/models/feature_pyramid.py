"""The feature pyramid shared by the four images."""

import keras

from pwoc3d_keras.models.convolutions import conv, scaled, upconv
from pwoc3d_keras.models.precision import compute_dtype, sub_network

# (name, channels, stride) of the bottom-up encoder.
ENCODER = (
    ("conv1a", 16, 2), ("conv1b", 16, 1),
    ("conv2a", 32, 2), ("conv2b", 32, 1),
    ("conv3a", 64, 2), ("conv3b", 64, 1),
    ("conv4a", 96, 2), ("conv4b", 96, 1),
    ("conv5a", 128, 2), ("conv5b", 128, 1),
    ("conv6a", 196, 2), ("conv6b", 196, 1),
)
# Skip connections of pyramid levels 5..2 and their channels.
SKIPS = (("conv5b", 128), ("conv4b", 96), ("conv3b", 64), ("conv2b", 32))


def feature_pyramid_network(dtype_policy, feature_pyramid=True, width=1.0, name="feature_pyramid_network"):
    """The feature tower: one image in, pyramid levels 6, 5, 4, 3, 2 out.

    Encoder: 3x3 convolutions (LeakyReLU 0.1), 16 s2, 16, 32 s2, 32, 64 s2,
    64, 96 s2, 96, 128 s2, 128, 196 s2, 196. With `feature_pyramid` (the FPN
    variant) level 6 is a 1x1 convolution of conv6b and each lower level l is

        refine_l(upsample_{l+1}(level_{l+1}) + conv{l}b)

    with a 4x4 stride-2 transposed convolution and a 3x3 convolution of the
    skip's channels. Without it (the paper's "basic" variant) the levels are
    conv6b, conv5b, conv4b, conv3b, conv2b.

    Input: (batch, H, W, 3) with H, W multiples of 64.
    Outputs: five maps (batch, H / 2**l, W / 2**l, C_l) for l = 6..2 with
    C = 196, 128, 96, 64, 32 (times `width`, see `PWOC3DConfig.width`), all
    in the compute dtype of `dtype_policy`.
    """
    # Under its own name: see `sub_network`.
    with keras.name_scope(name):
        image = keras.Input(shape=(None, None, 3), name="image", dtype=compute_dtype(dtype_policy))
        encoded = {}
        x = image
        for layer_name, channels, stride in ENCODER:
            x = conv(scaled(channels, width), layer_name, dtype_policy, strides=stride)(x)
            encoded[layer_name] = x
        if not feature_pyramid:
            levels = [encoded["conv6b"]] + [encoded[skip] for skip, _ in SKIPS]
            return sub_network(image, levels, name, dtype_policy)

        levels = [conv(scaled(196, width), "pyramid_top", dtype_policy, kernel_size=1)(encoded["conv6b"])]
        for level, (skip, channels) in zip(range(5, 1, -1), SKIPS):
            channels = scaled(channels, width)
            upsampled = upconv(channels, f"upsample_{level + 1}_to_{level}", dtype_policy)(levels[-1])
            merged = keras.layers.Add(name=f"merge_{level}", dtype=dtype_policy)([upsampled, encoded[skip]])
            levels.append(conv(channels, f"refine_{level}", dtype_policy)(merged))
        return sub_network(image, levels, name, dtype_policy)
