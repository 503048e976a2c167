"""Training and evaluation of PWOC-3D: data pipeline, losses, metrics, presets and the fit driver."""

from pwoc3d_keras.training.callbacks import BEST_MONITOR, RunState, TimeBudget, training_callbacks
from pwoc3d_keras.training.presets import PRESETS, TrainingPreset, get_preset
from pwoc3d_keras.training.scoring import score
from pwoc3d_keras.training.sources import dataset_split, preset_sources
from pwoc3d_keras.training.staging import copy_shared_weights
from pwoc3d_keras.training.trainer import build_model, compile_for_preset, train

__all__ = [
    "BEST_MONITOR",
    "PRESETS",
    "RunState",
    "TimeBudget",
    "TrainingPreset",
    "build_model",
    "compile_for_preset",
    "copy_shared_weights",
    "dataset_split",
    "get_preset",
    "preset_sources",
    "score",
    "train",
    "training_callbacks",
]
