"""The built-in procedural stereo scene flow dataset (no download needed).

Textured planar objects move rigidly (sideways, towards or away from the
camera, rotating slightly) in front of a slanted textured background, seen by
a moving rectified stereo rig under slightly changing illumination. Each of
the four images is ray cast, and the ground truth (forward, backward and the
occlusion masks) follows exactly from the geometry. See `dataset.py` for the
sample format and the disk layout, `scene.py` for the scene options.
"""

from pwoc3d_keras.data.synthetic.dataset import SyntheticScenes, SyntheticScenesOnDisk
from pwoc3d_keras.data.synthetic.scene import SceneOptions

__all__ = ["SceneOptions", "SyntheticScenes", "SyntheticScenesOnDisk"]
