"""PWOC-3D as a layer, for users who build it into their own models."""

import dataclasses

import keras

from pwoc3d_keras.contract import PRED_SCENE_FLOW
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.precision import resolve_policy
from pwoc3d_keras.models.pwoc3d import PWOC3D, as_image_dict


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

    The dtype policy is `config.dtype_policy`, else the layer's `dtype`
    argument, else Keras' global policy; the network computes in it and the
    outputs are float32. The layer does not cast its inputs (autocast off):
    the images go to the network's float32 preprocessing as given.
    """

    def __init__(self, config=None, return_all=False, **kwargs):
        if isinstance(config, dict):
            config = PWOC3DConfig.from_dict(config)
        config = config if config is not None else PWOC3DConfig()
        dtype = kwargs.pop("dtype", None)
        dtype = None if dtype is None else keras.dtype_policies.get(dtype).name
        if None not in (dtype, config.dtype_policy) and dtype != config.dtype_policy:
            raise ValueError(f"PWOC3DLayer got dtype={dtype!r} and config.dtype_policy={config.dtype_policy!r}; "
                             "give one of them")
        policy = resolve_policy(config.dtype_policy or dtype)
        kwargs["autocast"] = False
        super().__init__(dtype=policy, **kwargs)
        self.pwoc3d_config = dataclasses.replace(config, dtype_policy=policy)
        self.return_all = bool(return_all)
        self.network = PWOC3D(self.pwoc3d_config, name="pwoc3d")
        # `trainable=False` reached Layer.__init__ before the network existed.
        self.network.trainable = self.trainable

    def call(self, images, training=None):
        outputs = self.network(images, training=training)
        return outputs if self.return_all else outputs[PRED_SCENE_FLOW]

    def compute_output_spec(self, images, training=None):
        # The network's own specs: float32 outputs whatever the layer's policy.
        outputs = self.network.compute_output_spec(as_image_dict(images))
        return outputs if self.return_all else outputs[PRED_SCENE_FLOW]

    def get_config(self):
        return {
            **super().get_config(),
            "config": self.pwoc3d_config.to_dict(),
            "return_all": self.return_all,
        }
