"""Fixtures shared by the export tests."""

import pytest


@pytest.fixture(scope="session")
def checkpoint(recipe_checkpoint):
    """An authors'-format checkpoint of a full model (the recipe fixture's)."""
    return recipe_checkpoint("occ")


@pytest.fixture(scope="session")
def onnx_file(checkpoint, tmp_path_factory):
    """The float32 ONNX export of `checkpoint` (tf2onnx takes over a minute: made once)."""
    from pwoc3d_keras.export import export_pwoc3d

    return export_pwoc3d(checkpoint, tmp_path_factory.mktemp("onnx") / "pwoc3d.onnx", format="onnx", verbose=False)
