"""Inference for users: find inputs on disk, predict in batches, write results.

In a notebook:

    from pwoc3d_keras.inference import Predictor
    results = Predictor.from_file("pwoc3d-kitti.keras", batch_size=2).predict(samples)
    results[0]["scene_flow"]  # (height, width, 4) u, v, d0, d1 in pixels

`pwoc3d predict` (`cli/predict.py`) chains `discover_samples`,
`check_samples`, `size_batches`, `Predictor.predict_batch` and `write_outputs`.
"""

from pwoc3d_keras.inference.inputs import (
    ImageSamples,
    SampleFiles,
    check_samples,
    discover_samples,
    read_sample,
)
from pwoc3d_keras.inference.outputs import (
    OutputOptions,
    existing_files,
    picture_keys,
    planned_files,
    remove_outputs,
    write_outputs,
)
from pwoc3d_keras.inference.predictor import MemoryNeedError, Predictor, predict_scene_flow, size_batches

__all__ = [
    "ImageSamples",
    "MemoryNeedError",
    "OutputOptions",
    "Predictor",
    "SampleFiles",
    "check_samples",
    "discover_samples",
    "existing_files",
    "picture_keys",
    "planned_files",
    "predict_scene_flow",
    "read_sample",
    "remove_outputs",
    "size_batches",
    "write_outputs",
]
