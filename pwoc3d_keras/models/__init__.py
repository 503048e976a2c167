"""The PWOC-3D network, its configuration and weight loading."""

from pwoc3d_keras.models.checkpoint import load_authors_checkpoint
from pwoc3d_keras.models.config import VARIANTS, PWOC3DConfig
from pwoc3d_keras.models.loading import load_pwoc3d
from pwoc3d_keras.models.pwoc3d import PWOC3D
from pwoc3d_keras.models.pwoc3d_layer import PWOC3DLayer

__all__ = ["PWOC3D", "PWOC3DLayer", "PWOC3DConfig", "VARIANTS", "load_authors_checkpoint", "load_pwoc3d"]
