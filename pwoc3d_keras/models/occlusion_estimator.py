"""The per-level occlusion estimator."""

import keras

from pwoc3d_keras.models.convolutions import conv, scaled, upconv
from pwoc3d_keras.models.precision import compute_dtype, sub_network

# A new mask starts as "everything visible", sigmoid(2) = 0.88 at every pixel:
# with the authors' random kernel it would be a random 0.3..0.7 at each pixel,
# multiplicative noise on every warped map and cost volume until it is learnt,
# and the "fpn" weights of a staged start would see their inputs halved.
# Initialisation only: loaded weights replace it.
VISIBLE_LOGIT = 2.0


def occlusion_estimator(level, input_channels, dtype_policy, width=1.0):
    """Estimate a soft visibility mask of one warped feature map.

    One estimator per level serves the three warped maps (right t, left t+1,
    right t+1). Input: (batch, h, w, input_channels), the concatenation
    [features_left_t, warped, up_feat (1), up_mask (1)] (the last two, from
    level l+1 for the same warped map, absent at level 6). 3x3 convolutions
    128, 96, 64, 32, 16 (LeakyReLU; times `width`, see `PWOC3DConfig.width`),
    then a 3x3 convolution to 1 channel with
    sigmoid: the mask in [0, 1], 1 = visible. It learns without occlusion
    labels, from the scene-flow loss alone.

    Outputs: at level 2 the mask (batch, h, w, 1); above it `(mask, up_feat,
    up_mask)` with sigmoid 4x4 stride-2 transposed convolutions of the
    16-channel features and of the mask, each (batch, 2h, 2w, 1).

    A new estimator's mask is sigmoid(`VISIBLE_LOGIT`) everywhere (zero kernel).
    Input and outputs are in the compute dtype of `dtype_policy`.
    """
    name = f"occlusion_estimator_{level}"
    # Under its own name: see `sub_network`.
    with keras.name_scope(name):
        inputs = keras.Input(shape=(None, None, input_channels), name="features_and_warped",
                             dtype=compute_dtype(dtype_policy))
        x = inputs
        for index, filters in enumerate((128, 96, 64, 32), start=1):
            x = conv(scaled(filters, width), f"conv{index}", dtype_policy)(x)
        features = conv(scaled(16, width), "conv_features", dtype_policy)(x)
        mask = conv(1, "conv_mask", dtype_policy, activation="sigmoid", kernel_initializer="zeros",
                    bias_initializer=keras.initializers.Constant(VISIBLE_LOGIT))(features)
        if level == 2:
            return sub_network(inputs, mask, name, dtype_policy)
        up_feat = upconv(1, "upsample_features", dtype_policy, activation="sigmoid")(features)
        up_mask = upconv(1, "upsample_mask", dtype_policy, activation="sigmoid")(mask)
        return sub_network(inputs, [mask, up_feat, up_mask], name, dtype_policy)
