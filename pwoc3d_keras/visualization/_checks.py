"""Shape and value checks shared by the visualization functions."""

import numpy as np


def field(array, name, channels=None):
    """Return `array` as float64 `(height, width[, channels])`, else raise ValueError.

    `channels=None` asks for a 2-D map `(height, width)`; an int asks for
    `(height, width, channels)`. Empty maps are rejected too, since nothing
    could be drawn from them.
    """
    array = np.asarray(array, dtype=np.float64)
    expected = (2,) if channels is None else (3,)
    bad_channels = channels is not None and array.ndim == 3 and array.shape[2] != channels
    if array.ndim not in expected or bad_channels or 0 in array.shape:
        layout = "(height, width)" if channels is None else f"(height, width, {channels})"
        raise ValueError(f"{name}: expected an array of shape {layout}, got {array.shape}")
    return array


def same_grid(name, shape, other_name, other_shape):
    """Raise ValueError unless two arrays share the pixel grid `(height, width)`."""
    if tuple(shape[:2]) != tuple(other_shape[:2]):
        raise ValueError(f"{name} has shape {tuple(shape)} but {other_name} has shape {tuple(other_shape)}")


def positive_scale(value, name):
    """Return `value` as a float if it is finite and > 0, else raise ValueError."""
    if value is None:
        return None
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite value > 0, got {value}")
    return value


def mask(array, name, shape):
    """Return a boolean validity mask of the grid `shape`, else raise ValueError.

    Accepts booleans or numbers (non-zero = valid), as datasets store
    validity as float32 0 / 1.
    """
    array = np.asarray(array)
    if array.shape != tuple(shape[:2]):
        raise ValueError(f"{name}: expected a mask of shape {tuple(shape[:2])}, got {array.shape}")
    if array.dtype != bool and not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: validity mask contains NaN or infinite values")
    return array.astype(bool)
