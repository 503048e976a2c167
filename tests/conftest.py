"""Test configuration shared by the whole suite.

The Keras backend is chosen per test process through `KERAS_BACKEND`
(`tests/run_all_backends.sh` runs the suite once per backend); TensorFlow is the
default so that a bare `pytest` works.
"""

import os
import pathlib

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import pytest  # noqa: E402

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
FIXTURES = SHARED / "fixtures"


@pytest.fixture(scope="session")
def fixtures_dir():
    if not FIXTURES.is_dir():
        pytest.fail(f"reference fixtures not found at {FIXTURES}; ../shared must lie beside the repository")
    return FIXTURES
