"""The per-level scene flow estimator."""

import keras

from pwoc3d_keras.models.convolutions import BilinearUpsampling, conv, scaled, upconv
from pwoc3d_keras.models.precision import compute_dtype, sub_network

# Channels of the estimator's last features, which level 2 hands to the context network.
FEATURES = 32


def scene_flow_estimator(level, input_channels, dtype_policy, width=1.0):
    """Estimate scene flow at one pyramid level from cost volumes and features.

    Input: (batch, h, w, input_channels), the concatenation
    [cv_right_t (2r+1), cv_left_t1 ((2r+1)^2), cv_right_t1 ((2r+1)^2),
    features_left_t, up_flow (4), up_feature (4)] (the last two absent at
    level 6). 3x3 convolutions 128, 128, 96, 64, 32 (LeakyReLU; the 32-channel
    map is the level's features; channels times `width`, see
    `PWOC3DConfig.width`), then a linear 3x3 convolution to 4 channels: the
    estimate (u, v, d0, d1) in pixels / 20.

    Outputs: at level 2, `(features (batch, h, w, FEATURES * width), estimate (batch, h, w, 4))`
    for the context network; above it, `(estimate, up_flow, up_feature)` with
    two learned 4x4 stride-2 transposed convolutions to (batch, 2h, 2w, 4)
    (the paper upsamples bilinearly; the authors' code and weights use these;
    the estimate's starts as a bilinear upsampling).

    Input and outputs are in the compute dtype of `dtype_policy`.
    """
    name = f"scene_flow_estimator_{level}"
    # Under its own name: see `sub_network`.
    with keras.name_scope(name):
        inputs = keras.Input(shape=(None, None, input_channels), name="cost_and_features",
                             dtype=compute_dtype(dtype_policy))
        x = inputs
        for index, filters in enumerate((128, 128, 96, 64), start=1):
            x = conv(scaled(filters, width), f"conv{index}", dtype_policy)(x)
        features = conv(scaled(FEATURES, width), "conv_features", dtype_policy)(x)
        estimate = conv(4, "conv_estimate", dtype_policy, activation=None)(features)
        if level == 2:
            return sub_network(inputs, [features, estimate], name, dtype_policy)
        # Bilinear at initialisation, so that from the first step every level
        # warps by the estimate of the level above rather than by a random mix of
        # its four channels (the estimates are in full-resolution units: no scale).
        up_flow = upconv(4, "upsample_estimate", dtype_policy, activation=None,
                         kernel_initializer=BilinearUpsampling())(estimate)
        up_feature = upconv(4, "upsample_features", dtype_policy, activation=None)(features)
        return sub_network(inputs, [estimate, up_flow, up_feature], name, dtype_policy)
