"""Training and evaluation of PWOC-3D: data pipeline, losses, metrics, recipes and the fit driver."""

from pwoc3d_keras.training.callbacks import BEST_MONITOR, RunState, TimeBudget, training_callbacks
from pwoc3d_keras.training.recipes import RECIPES, TrainingRecipe, get_recipe
from pwoc3d_keras.training.scoring import score
from pwoc3d_keras.training.sources import dataset_split, recipe_sources
from pwoc3d_keras.training.staging import copy_shared_weights
from pwoc3d_keras.training.trainer import build_model, compile_for_recipe, train

__all__ = [
    "BEST_MONITOR",
    "RECIPES",
    "RunState",
    "TimeBudget",
    "TrainingRecipe",
    "build_model",
    "compile_for_recipe",
    "copy_shared_weights",
    "dataset_split",
    "get_recipe",
    "recipe_sources",
    "score",
    "train",
    "training_callbacks",
]
