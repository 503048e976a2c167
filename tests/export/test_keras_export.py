"""`.keras` export: the loaded model computes exactly what the exported one did."""

import keras
import numpy as np
import pytest

from pwoc3d_keras.export import export_pwoc3d
from pwoc3d_keras.models import load_pwoc3d
from export_checks import random_images

pytestmark = [pytest.mark.multibackend, pytest.mark.large]


def test_keras_round_trip(checkpoint, tmp_path):
    model = load_pwoc3d(checkpoint)
    path = tmp_path / "pwoc3d.keras"
    export_pwoc3d(model, path, format="keras", verbose=False)
    assert [p.name for p in tmp_path.iterdir()] == ["pwoc3d.keras"]
    images = random_images(1, 64, 128)
    expected = model(images, training=False)
    actual = load_pwoc3d(path)(images, training=False)
    # Equal up to the run-to-run round-off of multi-threaded float reductions,
    # which the recipe checkpoint's pixel-sized warps amplify (1.1e-6 of the max seen).
    for key in ("scene_flow", "occlusion"):
        reference = keras.ops.convert_to_numpy(expected[key])
        np.testing.assert_allclose(
            keras.ops.convert_to_numpy(actual[key]), reference, rtol=0, atol=1e-5 * np.abs(reference).max()
        )
