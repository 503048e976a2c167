"""How much memory one prediction needs, and how much the machine has free.

A prediction's peak resident memory grows with the pixels of the frames and
with those the network runs at (their size, or a smaller one, rounded to
multiples of 64), times the batch:

    peak ~ RUNTIME_BYTES[runtime] + weights
           + batch * (H * W * INPUT_BYTES_PER_PIXEL + h64 * w64 * BYTES_PER_PIXEL[runtime][compute dtype])

The runtime is the Keras backend of a Keras model, or onnxruntime for an
`OnnxNetwork`. The constants come from peaks of the full variant measured
with `benchmarks/memory.py` (the table in docs/inference.md); the other
variants and narrower networks need less, so the estimate bounds them too.
"""

import math
import os

from pwoc3d_keras.constants import network_side
from pwoc3d_keras.inference.onnx_network import RUNTIME as ONNX_RUNTIME
from pwoc3d_keras.inference.onnx_network import OnnxNetwork

GIB = 2**30
# Measured peaks (benchmarks/memory.py, full variant, three sizes from 0.47 to 2.65 megapixels, and
# 6.3 on TensorFlow; a 2-core Xeon, and for JAX's compiled calls a 2-core AMD EPYC) fit
# peak = runtime + pixels * per_pixel closely; the constants are the fits plus about 10 %. float16
# is not measured and takes float32's figures, which bound it. JAX's are those of its compiled
# call, which a Predictor makes from the first batch (`predictor.EAGER_BATCHES`): XLA holds more
# activations at once than the eager operations did (about twice the peak per pixel).
# Memory of the backend's runtime and the package, before any frame.
# onnxruntime's (an `OnnxNetwork`, whose file does not say whether it is int8): fits of its float32
# and int8 exports' peaks (a 2-core AMD EPYC) had 0.04-0.15 GiB at no pixels and 551 (float32) to
# 831 (int8) bytes a pixel, the frames included; the constants bound the int8 file's, the larger.
RUNTIME_BYTES = {"tensorflow": int(0.85 * GIB), "jax": int(1.4 * GIB), "torch": int(0.75 * GIB),
                 "onnxruntime": int(0.2 * GIB)}
# What a frame costs at its own size, whatever size the network runs at: the four images decoded
# and as float32 (4 x 3 x (1 + 4) bytes), the scene flow brought back and written (2 x 16), margin.
INPUT_BYTES_PER_PIXEL = 128
# Peak activation memory per network pixel of one frame, by backend and compute dtype (the fitted
# per-pixel peak less INPUT_BYTES_PER_PIXEL, which the fit's frames included).
BYTES_PER_PIXEL = {
    "tensorflow": {"float32": 896, "bfloat16": 640, "float16": 896},
    "jax": {"float32": 1568, "bfloat16": 1568, "float16": 1568},
    "torch": {"float32": 768, "bfloat16": 576, "float16": 768},
    "onnxruntime": {"float32": 780},
}


def network_pixels(height, width):
    """Pixels of the size the network runs at (`constants.network_side`)."""
    return network_side(height) * network_side(width)


def _runtime(model):
    """(runtime, compute dtype, weight bytes) of a Keras model or an `OnnxNetwork`."""
    if isinstance(model, OnnxNetwork):
        # An int8 export's activations between its convolutions stay float32.
        return ONNX_RUNTIME, "float32", model.weight_bytes
    import keras

    dtype = keras.dtype_policies.get(model.dtype_policy).compute_dtype
    return keras.backend.backend(), dtype, sum(math.prod(weight.shape) * 4 for weight in model.weights)


def fixed_bytes(model):
    """The part of the peak that does not grow with the frame: the runtime and the weights."""
    runtime, _, weights = _runtime(model)
    return int(RUNTIME_BYTES[runtime] + weights)


def bytes_per_pixel(model):
    """Peak activation bytes per network pixel of one frame, for `model`'s runtime and compute dtype."""
    runtime, dtype, _ = _runtime(model)
    return BYTES_PER_PIXEL[runtime][dtype]


def frame_bytes(model, height, width, batch_size=1, run_size=None):
    """The part of the peak that grows with the frames: `batch_size` of `height` x `width`.

    `run_size` is the (height, width) the network runs them at (`Predictor`'s
    scale), by default their own; the frames themselves are held at their size.
    """
    network = network_pixels(*(run_size or (height, width)))
    return batch_size * (height * width * INPUT_BYTES_PER_PIXEL + network * bytes_per_pixel(model))


def estimate_peak_bytes(model, height, width, batch_size=1, run_size=None):
    """The peak resident bytes of a process that predicts `batch_size` frames of `height` x `width` with `model`."""
    return fixed_bytes(model) + frame_bytes(model, height, width, batch_size, run_size)


def needed_bytes(model, height, width, batch_size, resident, run_size=None):
    """Memory a process holding `resident` bytes must still take for the prediction.

    The estimated peak less what it holds, but at least the frames' part: a
    process that holds more than the runtime (a notebook's data) still needs it.
    """
    return max(estimate_peak_bytes(model, height, width, batch_size, run_size) - resident,
               frame_bytes(model, height, width, batch_size, run_size))


def resident_bytes():
    """This process's resident memory now, or None where /proc is missing."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


def available_bytes(proc="/proc", cgroup="/sys/fs/cgroup"):
    """Memory this process can still take: the system's MemAvailable, lowered by a cgroup limit.

    None where neither can be read (not Linux): the caller then does not check.
    `proc` and `cgroup` are where Linux mounts them.
    """
    candidates = []
    try:
        with open(os.path.join(proc, "meminfo")) as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    candidates.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    for limit_file, usage_file in (("memory.max", "memory.current"),
                                   ("memory/memory.limit_in_bytes", "memory/memory.usage_in_bytes")):
        try:
            with open(os.path.join(cgroup, limit_file)) as f:
                limit = f.read().strip()
            with open(os.path.join(cgroup, usage_file)) as f:
                usage = int(f.read().strip())
        except (OSError, ValueError):
            continue
        # cgroup v2 says "max" and v1 a number near 2**63 where there is no limit.
        if limit != "max" and int(limit) < 2**60:
            candidates.append(max(0, int(limit) - usage))
        break
    return min(candidates) if candidates else None
