"""PWOC-3D: occlusion-aware stereo scene flow in Keras 3."""

__version__ = "0.4.2"
