"""Scene flow for samples of any size, predicted in batches of samples of equal size."""

import keras
import numpy as np

from pwoc3d_keras.contract import IMAGE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.models import load_pwoc3d


def size_batches(sizes, batch_size):
    """Group sample indices into batches of equal `(height, width)`, at most `batch_size` each.

    Sizes are taken in order of first appearance and indices keep their order
    within a size, so equal-size inputs give batches of consecutive samples.
    Returns a list of index lists.
    """
    batch_size = _positive_batch_size(batch_size)
    by_size = {}
    for index, size in enumerate(sizes):
        by_size.setdefault(tuple(size), []).append(index)
    return [
        indices[start : start + batch_size]
        for indices in by_size.values()
        for start in range(0, len(indices), batch_size)
    ]


class Predictor:
    """Run a PWOC-3D model (or a model built around `PWOC3DLayer`) over samples.

    Args:
        model: a Keras model taking the dict of IMAGE_KEYS images and returning
            either the output dict of `PWOC3D` or the scene flow tensor alone.
        batch_size: how many samples of equal size go through the model at once.

    A sample is a dict keyed by IMAGE_KEYS of float RGB `(height, width, 3)`
    in [0, 1]; a result a dict with "scene_flow" float32 `(height, width, 4)`
    u, v, d0, d1 in pixels and, when the model estimates occlusion,
    "occlusion" float32 `(height / 4, width / 4, 3)` (sizes rounded to
    multiples of 64 first), the soft visibility of right t, left t+1, right t+1.
    """

    def __init__(self, model, batch_size=1):
        self.model = model
        self.batch_size = _positive_batch_size(batch_size)

    @classmethod
    def from_file(cls, path, batch_size=1):
        """A predictor for the weights at `path`, in any format `load_pwoc3d` reads."""
        return cls(load_pwoc3d(path), batch_size)

    def predict(self, samples):
        """Results for a sequence of samples, in their order (see the class docstring)."""
        checked = [_checked_sample(sample, index) for index, sample in enumerate(samples)]
        results = [None] * len(checked)
        for batch in size_batches([sample[IMAGE_KEYS[0]].shape[:2] for sample in checked], self.batch_size):
            for index, result in zip(batch, self.predict_batch([checked[i] for i in batch])):
                results[index] = result
        return results

    def predict_batch(self, samples):
        """Results for a list of samples of one size, in one call of the model."""
        checked = [_checked_sample(sample, index) for index, sample in enumerate(samples)]
        sizes = {sample[IMAGE_KEYS[0]].shape for sample in checked}
        if len(sizes) != 1:
            raise PWOC3DError(f"a batch needs samples of one size, got {sorted(sizes)}")
        inputs = {key: np.stack([sample[key] for sample in checked]) for key in IMAGE_KEYS}
        # A direct call instead of `model.predict_on_batch`: sizes vary between
        # inputs, and a compiled predict function is retraced for every new size.
        outputs = self.model(inputs, training=False)
        if not isinstance(outputs, dict):
            outputs = {PRED_SCENE_FLOW: outputs}
        arrays = {
            key: np.asarray(keras.ops.convert_to_numpy(outputs[key]), dtype=np.float32)
            for key in (PRED_SCENE_FLOW, PRED_OCCLUSION)
            if key in outputs
        }
        return [{key: array[i] for key, array in arrays.items()} for i in range(len(checked))]


def predict_scene_flow(model, samples, batch_size=1):
    """`Predictor(model, batch_size).predict(samples)`: one result dict per sample, in order."""
    return Predictor(model, batch_size).predict(samples)


def _positive_batch_size(batch_size):
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise PWOC3DError(f"batch_size must be a positive integer, got {batch_size!r}")
    return int(batch_size)


def _checked_sample(sample, index):
    """`sample` with float32 arrays, or PWOC3DError naming the sample, key and shape at fault."""
    missing = [key for key in IMAGE_KEYS if key not in sample]
    if missing:
        raise PWOC3DError(f"sample {index}: missing images {missing}; expected keys {IMAGE_KEYS}")
    arrays = {key: np.asarray(sample[key], dtype=np.float32) for key in IMAGE_KEYS}
    reference = arrays[IMAGE_KEYS[0]].shape
    for key, array in arrays.items():
        if array.ndim != 3 or array.shape[2] != 3:
            raise PWOC3DError(f"sample {index}: {key} must be (height, width, 3), got {array.shape}")
        if array.shape != reference:
            raise PWOC3DError(f"sample {index}: {key} is {array.shape} but {IMAGE_KEYS[0]} is {reference}")
    return arrays
