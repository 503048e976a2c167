"""Fixtures shared by the export tests."""

import pytest


@pytest.fixture(scope="session")
def checkpoint(recipe_checkpoint):
    """An authors'-format checkpoint of a full model (the recipe fixture's)."""
    return recipe_checkpoint("occ")

