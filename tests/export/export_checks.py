"""Inputs and the comparison shared by the export tests."""

import numpy as np

from pwoc3d_keras.contract import IMAGE_KEYS


def random_images(batch, height, width, seed=0):
    """Four random RGB images in [0, 1]: non-trivial features with random weights."""
    rng = np.random.default_rng(seed)
    return {key: rng.random((batch, height, width, 3), dtype=np.float32) for key in IMAGE_KEYS}


def assert_close(actual, expected, name):
    """Max abs difference within 1e-4 of the output's magnitude."""
    assert actual.shape == expected.shape, (name, actual.shape, expected.shape)
    bound = 1e-4 * float(np.abs(expected).max())
    difference = float(np.abs(actual - expected).max())
    assert difference <= bound, f"{name}: max abs difference {difference:.3g} > {bound:.3g}"
