"""Fixtures shared by the export tests."""

import pytest


@pytest.fixture(scope="session")
def checkpoint(fixtures_dir):
    """The authors'-format checkpoint of a randomly initialised full model."""
    return str(fixtures_dir / "official" / "checkpoint" / "pwoc3d-random")
