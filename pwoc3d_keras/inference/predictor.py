"""Scene flow for samples of any size, predicted in batches of samples of equal size."""

import collections
import contextlib
import math
import os

import cv2
import numpy as np

from pwoc3d_keras.constants import SIZE_MULTIPLE
from pwoc3d_keras.contract import IMAGE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.inference import memory
from pwoc3d_keras.inference.onnx_network import OnnxNetwork

# Keras is imported where a Keras model is called, not here: a Predictor of an
# ONNX file (`OnnxNetwork`) runs without Keras and its backend, whose import is
# most of a one-frame command's time.


# How many batches of one run size a Predictor runs eagerly before it compiles
# the model's call for that size, per backend (full network, 375x1242 frames,
# benchmarks/predictor_frames.py; docs/inference.md). On TensorFlow the first
# compiled frame takes 1.7 s (2-core Xeon) to 5.2 s (2-core AMD EPYC) longer
# than an eager one, and each later frame 40-60 % less, so compiling pays
# from a size's third to fifth frame depending on the machine: two eager
# batches keep a one- or two-frame command eager, and cost a long run about
# two compiled frames. Eager JAX compiles every operation on its first call, which
# takes twice as long as compiling the whole call (24 s against 12 s), so JAX
# compiles at once. PyTorch runs eagerly (`torch.compile` of the network had
# not finished after 12 minutes).
EAGER_BATCHES = {"tensorflow": 2, "jax": 0}


def load_network(path, dtype_policy=None):
    """The network at `path`: an `OnnxNetwork` for a `.onnx` file, else the Keras model `load_pwoc3d` reads.

    `dtype_policy` is `load_pwoc3d`'s; an ONNX file computes in the precision
    it was exported in, so it takes none but "float32" (or None).
    """
    if os.fspath(path).endswith(".onnx"):
        if dtype_policy not in (None, "float32"):
            raise PWOC3DError(f"{path} computes in the precision it was exported in; a dtype policy "
                              f"({dtype_policy!r}) applies to Keras models only")
        return OnnxNetwork(path)
    from pwoc3d_keras.models import load_pwoc3d

    return load_pwoc3d(path, dtype_policy=dtype_policy)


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
            either the output dict of `PWOC3D` or the scene flow tensor alone;
            or an `OnnxNetwork` (an ONNX export, run by onnxruntime).
        batch_size: how many samples of equal size go through the model at once.
        scale: run the network on the images resized by this factor in (0, 1]
            and bring the scene flow back to the input size (bilinear, with u,
            d0, d1 times the width ratio and v times the height ratio): less
            memory and time, less accuracy (docs/inference.md).
        max_pixels: resize any frame larger than this many pixels down to it
            (keeping its aspect ratio), as `scale` does; with both, the smaller
            size wins.
        check_memory: before each batch, compare the estimated peak memory
            (`inference.memory`) with the memory available and raise
            `MemoryNeedError` instead of running out of it.

    A sample is a dict keyed by IMAGE_KEYS of float RGB `(height, width, 3)`
    in [0, 1]; a result a dict with "scene_flow" float32 `(height, width, 4)`
    u, v, d0, d1 in pixels and, when the model estimates occlusion,
    "occlusion" float32 `(h / 4, w / 4, 3)`, the soft visibility of right t,
    left t+1, right t+1 at the network's size (h, w: the size it ran at,
    rounded to multiples of 64).

    The first batches of each run size go through a Keras model eagerly and
    the later ones through a compiled call (`EAGER_BATCHES`): the same numbers
    but for rounding, up to twice as fast per frame, after one compilation per
    size. onnxruntime runs its graph as it is.
    """

    def __init__(self, model, batch_size=1, scale=1.0, max_pixels=None, check_memory=True):
        self.model = model
        self._compiled_calls = {}
        self._batches_run = collections.Counter()
        self.batch_size = _positive_batch_size(batch_size)
        if not (isinstance(scale, (int, float)) and 0 < scale <= 1):
            raise PWOC3DError(f"scale must be in (0, 1], got {scale!r}")
        if max_pixels is not None and not (isinstance(max_pixels, (int, np.integer))
                                           and max_pixels >= SIZE_MULTIPLE * SIZE_MULTIPLE):
            raise PWOC3DError(f"max_pixels must be an integer of at least {SIZE_MULTIPLE * SIZE_MULTIPLE} "
                              f"({SIZE_MULTIPLE}x{SIZE_MULTIPLE}), got {max_pixels!r}")
        self.scale = float(scale)
        self.max_pixels = max_pixels
        self.check_memory = check_memory

    @classmethod
    def from_file(cls, path, batch_size=1, **options):
        """A predictor for the network at `path` (`load_network`: an ONNX file or any format
        `load_pwoc3d` reads); options as the class's."""
        return cls(load_network(path), batch_size, **options)

    @property
    def output_keys(self):
        """The keys of each result: PRED_SCENE_FLOW, and PRED_OCCLUSION where the model estimates it."""
        if isinstance(self.model, OnnxNetwork):
            keys = self.model.output_keys
        else:
            keys = tuple(self.model.output) if isinstance(self.model.output, dict) else (PRED_SCENE_FLOW,)
        return tuple(key for key in (PRED_SCENE_FLOW, PRED_OCCLUSION) if key in keys)

    def network_input_size(self, height, width):
        """The size a `height` x `width` frame is resized to before the network (`scale`, `max_pixels`)."""
        factor = self.scale
        if self.max_pixels is not None:
            factor = min(factor, math.sqrt(self.max_pixels / (height * width)))
        if factor >= 1:
            return height, width
        size = _scaled(height, width, factor)
        if min(size) < SIZE_MULTIPLE:
            raise PWOC3DError(f"a {height}x{width} frame scaled to {size[0]}x{size[1]} is under the network's "
                              f"{SIZE_MULTIPLE}x{SIZE_MULTIPLE} minimum; use a larger scale or max_pixels")
        return size

    def ensure_memory(self, height, width, batch_size):
        """Raise `MemoryNeedError` if `batch_size` frames of `height` x `width` would not fit in memory.

        Compares the estimated peak (`inference.memory`) less what the process
        holds already with the memory available; does nothing where either
        cannot be read or `check_memory` is off. A size that `scale` or
        `max_pixels` would shrink under 64x64 raises `PWOC3DError` either way.
        """
        run_size = self.network_input_size(height, width)
        if not self.check_memory:
            return
        available, resident = memory.available_bytes(), memory.resident_bytes()
        if available is None or resident is None:
            return
        need = memory.needed_bytes(self.model, height, width, batch_size, resident, run_size)
        if need > available:
            raise MemoryNeedError(height, width, batch_size, need, available,
                                  self._fitting_scale(height, width, batch_size, available, resident))

    def _fitting_scale(self, height, width, batch_size, available, resident):
        """The largest scale, in steps of 0.01, whose need fits in `available` bytes; None if none does."""
        for hundredths in range(int(self.scale * 100), 0, -1):
            size = _scaled(height, width, hundredths / 100)
            if min(size) < SIZE_MULTIPLE:
                return None
            if memory.needed_bytes(self.model, height, width, batch_size, resident, size) <= available:
                return hundredths / 100
        return None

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
        height, width = checked[0][IMAGE_KEYS[0]].shape[:2]
        self.ensure_memory(height, width, len(checked))
        run_size = self.network_input_size(height, width)
        inputs = {key: np.stack([_resized(sample[key], run_size) for sample in checked]) for key in IMAGE_KEYS}
        outputs = self._call(inputs)
        if not isinstance(outputs, dict):
            outputs = {PRED_SCENE_FLOW: outputs}
        arrays = {key: np.asarray(_to_numpy(outputs[key]), dtype=np.float32)
                  for key in (PRED_SCENE_FLOW, PRED_OCCLUSION) if key in outputs}
        results = [{key: array[i] for key, array in arrays.items()} for i in range(len(checked))]
        if run_size != (height, width):
            for result in results:
                result[PRED_SCENE_FLOW] = _scene_flow_at(result[PRED_SCENE_FLOW], (height, width))
        return results

    def _call(self, inputs):
        """The model's outputs for `inputs`, eagerly or through the compiled call (`EAGER_BATCHES`)."""
        if isinstance(self.model, OnnxNetwork):
            return self.model(inputs)
        import keras

        size = inputs[IMAGE_KEYS[0]].shape
        eager_batches = EAGER_BATCHES.get(keras.backend.backend())
        compiled = eager_batches is not None and self._batches_run[size] >= eager_batches
        self._batches_run[size] += 1
        if not compiled:
            with _without_gradients():
                return self.model(inputs, training=False)
        if size not in self._compiled_calls:
            self._compiled_calls[size] = _compiled_call(self.model)
        return self._compiled_calls[size](inputs)


def _compiled_call(model):
    """`model(inputs, training=False)` compiled by the backend, for the input size of its first call.

    A Predictor keeps one per input size, and not Keras' `predict_on_batch`,
    whose one predict function would be traced again for each size, with
    TensorFlow's warnings of a function traced again and again. Under JAX the
    call is stateless and takes the variables' current values on every call,
    so a model trained between calls runs with its new weights, as under
    TensorFlow, whose graph reads the variables themselves.
    """
    import keras

    if keras.backend.backend() == "tensorflow":
        import tensorflow as tf

        return tf.function(lambda inputs: model(inputs, training=False))
    import jax

    stateless = jax.jit(lambda trainable, non_trainable, inputs: model.stateless_call(
        trainable, non_trainable, inputs, training=False)[0])
    return lambda inputs: stateless([v.value for v in model.trainable_variables],
                                    [v.value for v in model.non_trainable_variables], inputs)


class MemoryNeedError(PWOC3DError):
    """A prediction would need more memory than the machine has available.

    `need` and `available` are bytes; `scale` the largest scale at which the
    frame fits (None if none does).
    """

    def __init__(self, height, width, batch_size, need, available, scale):
        self.need, self.available, self.scale = need, available, scale
        frames = f"{batch_size} frames" if batch_size > 1 else "a frame"
        message = (f"{frames} of {height}x{width} would need about {need / memory.GIB:.1f} GiB more memory; "
                   f"{available / memory.GIB:.1f} GiB is available")
        if scale is not None:
            pixels = round(height * scale) * round(width * scale)
            message += (f"; run it at a smaller size: scale {scale} or max_pixels {pixels} "
                        f"(pwoc3d predict --scale {scale} / --max-pixels {pixels})")
        else:
            message += "; no scale down to the network's 64x64 minimum fits"
        if batch_size > 1:
            message += ", or with a smaller batch"
        super().__init__(message)


def predict_scene_flow(model, samples, batch_size=1):
    """`Predictor(model, batch_size).predict(samples)`: one result dict per sample, in order."""
    return Predictor(model, batch_size).predict(samples)


def _scaled(height, width, factor):
    """(height, width) times `factor`, rounded to whole pixels (at least 1)."""
    return max(1, round(height * factor)), max(1, round(width * factor))


def _without_gradients():
    """A context in which the model's call records nothing for backpropagation.

    PyTorch records the autograd graph of every call on trainable weights, and
    with it every intermediate activation, until the outputs are freed: 4.5 times
    the peak memory of TensorFlow (benchmarks/memory.py). Keras' own `predict`
    turns it off the same way; the other backends record nothing outside a
    gradient computation.
    """
    import keras

    if keras.backend.backend() == "torch":
        import torch

        return torch.no_grad()
    return contextlib.nullcontext()


def _to_numpy(output):
    if isinstance(output, np.ndarray):
        return output
    import keras

    return keras.ops.convert_to_numpy(output)


def _resized(image, size):
    """`image` (h, w, 3) at `size` (height, width); area averaging, the anti-aliased way down."""
    if image.shape[:2] == tuple(size):
        return image
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def _scene_flow_at(scene_flow, size):
    """Scene flow (h, w, 4) in pixels of its own grid, brought to `size`: bilinear, in that grid's pixels.

    u, d0 and d1 are horizontal distances (times width ratio), v vertical (times the height ratio).
    """
    height, width = size
    resized = cv2.resize(scene_flow, (width, height), interpolation=cv2.INTER_LINEAR)
    sx, sy = width / scene_flow.shape[1], height / scene_flow.shape[0]
    return resized * np.array([sx, sy, sx, sx], dtype=np.float32)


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
