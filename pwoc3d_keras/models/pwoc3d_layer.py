"""PWOC-3D as a layer, for users who build it into their own models."""

import keras

from pwoc3d_keras.contract import MULTISCALE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.pwoc3d import PWOC3D


@keras.saving.register_keras_serializable(package="pwoc3d")
class PWOC3DLayer(keras.layers.Layer):
    """The whole PWOC-3D network as one Keras layer.

    Call it with the four images (a dict keyed by IMAGE_KEYS or a list in
    that order, each (batch, H, W, 3) RGB in [0, 1]). It returns the scene
    flow (batch, H, W, 4) in pixels, or with `return_all=True` the model's
    whole output dict (multi-scale estimates, occlusion masks).

    Weights come with it when the surrounding model is saved as `.keras`;
    to start from the authors' or our trained weights, load them into
    `layer.network` (a `PWOC3D` model), e.g.
    `layer.network.set_weights(load_pwoc3d(path).get_weights())`.
    """

    def __init__(self, config=None, return_all=False, **kwargs):
        super().__init__(**kwargs)
        if isinstance(config, dict):
            config = PWOC3DConfig.from_dict(config)
        self.pwoc3d_config = config if config is not None else PWOC3DConfig()
        self.return_all = bool(return_all)
        self.network = PWOC3D(self.pwoc3d_config, name="pwoc3d")
        # `trainable=False` reached Layer.__init__ before the network existed.
        self.network.trainable = self.trainable

    def call(self, images, training=None):
        outputs = self.network(images, training=training)
        return outputs if self.return_all else outputs[PRED_SCENE_FLOW]

    def compute_output_shape(self, input_shape):
        shapes = list(input_shape.values()) if isinstance(input_shape, dict) else list(input_shape)
        batch, height, width = tuple(shapes[0])[:3]
        scene_flow = (batch, height, width, 4)
        if not self.return_all:
            return scene_flow
        shapes = {PRED_SCENE_FLOW: scene_flow}
        shapes.update({key: (batch, None, None, 4) for key in MULTISCALE_KEYS})
        if self.pwoc3d_config.occlusion:
            shapes[PRED_OCCLUSION] = (batch, None, None, 3)
        return shapes

    def get_config(self):
        return {
            **super().get_config(),
            "config": self.pwoc3d_config.to_dict(),
            "return_all": self.return_all,
        }
