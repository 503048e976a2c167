"""Occlusion masking: suppress warped features where the estimator sees occlusion."""

import keras


@keras.saving.register_keras_serializable(package="pwoc3d")
class OcclusionMask(keras.layers.Layer):
    """Multiply warped features by a soft visibility mask, broadcast over channels.

        out[b, y, x, c] = warped[b, y, x, c] * mask[b, y, x, 0]

    Occluded pixels (mask near 0) then add nothing to the cost volume, which
    is how PWOC-3D keeps occluded regions from producing false matches.

    Inputs: `[warped, mask]`, warped (batch, height, width, channels), mask
    (batch, height, width, 1) in [0, 1], 1 = visible. Output: like warped, float32.

    Float32 under every network dtype policy (unless `dtype` is given): it
    sits between the float32 warp and the float32 cost volume, and a half
    type here would round the warped features on their way.
    """

    def __init__(self, **kwargs):
        super().__init__(**{"dtype": "float32", **kwargs})

    def call(self, inputs):
        warped, mask = inputs
        return warped * mask

    def compute_output_shape(self, input_shape):
        return tuple(input_shape[0])
