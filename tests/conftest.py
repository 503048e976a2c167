"""Test configuration shared by the whole suite.

The Keras backend is chosen per test process through `KERAS_BACKEND`
(`tests/run_all_backends.sh` runs the suite once per backend); TensorFlow is the
default so that a bare `pytest` works.

Tiers, as keras-hub has them: a bare `pytest` runs the default tier (small
networks, small images, in-process CLIs); `--run-large` adds the tests marked
`large` (full-size networks, parity with the authors' outputs, exports,
subprocess CLIs, kills and full disks), `--run-extra-large` adds those marked
`extra_large` (several processes, whole CLI training runs) and the large
ones. Select one tier alone with `-m large` or `-m extra_large`.

`@pytest.mark.large_under("jax")` puts a default-tier test in the large tier
under the backends named: JAX compiles every new step and shape, so a test
that trains or predicts at several shapes takes 3-8 times its TensorFlow time
there; it still runs on every backend, the slow one in the slower tier.
"""

import atexit
import os
import pathlib
import resource
import shutil
import signal
import subprocess
import sys
import tempfile

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
# JAX compiles every training and validation step anew for each model; the
# same step of another model of the same shape then comes from this cache
# (a resumed run's second `train`: 71 -> 43 s).
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="pwoc3d-tests-jax-cache-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

import pytest  # noqa: E402

# The fixture helpers (recipe checkpoint, authors'-format writer) live beside
# the model tests; tests in other folders use them through the fixtures below.
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent / "models"))

import recipe  # noqa: E402


TIERS = {"large": "--run-large", "extra_large": "--run-extra-large"}


def pytest_addoption(parser):
    parser.addoption("--run-large", action="store_true", default=False,
                     help="also run the tests marked large (full-size networks, exports, subprocesses)")
    parser.addoption("--run-extra-large", action="store_true", default=False,
                     help="also run the tests marked extra_large (several processes, whole training runs) "
                          "and those marked large")


# Selection by marker (`-m`, as tests/run_all_backends.sh selects a tier) runs
# after this hook, so the tier given here is the tier a test is selected in.
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    backend = os.environ["KERAS_BACKEND"]
    for item in items:
        marker = item.get_closest_marker("large_under")
        if marker is not None and backend in marker.args:
            item.add_marker(pytest.mark.large)
    extra_large = config.getoption("--run-extra-large")
    enabled = {"large": extra_large or config.getoption("--run-large"), "extra_large": extra_large}
    for item in items:
        for tier, option in TIERS.items():
            if tier in item.keywords and not enabled[tier]:
                item.add_marker(pytest.mark.skip(reason=f"{tier} tier: run with {option}"))


# What the `full_disk` folder holds before writes fail.
FULL_DISK_BYTES = 1 << 20


def _limit_file_size():
    # Ignored, SIGXFSZ no longer kills the child: the write fails with EFBIG.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FULL_DISK_BYTES, FULL_DISK_BYTES))


@pytest.fixture
def full_disk(tmp_path):
    """`(folder, preexec_fn)`: a child process started with `preexec_fn` cannot write `FULL_DISK_BYTES` there.

    A tmpfs of that size mounted on `folder` (ENOSPC; `preexec_fn` is None);
    where mounting is not permitted, `RLIMIT_FSIZE` in the child with SIGXFSZ
    ignored (EFBIG, for any one file of the child larger than that).
    """
    folder = tmp_path / "disk"
    folder.mkdir()
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={FULL_DISK_BYTES}", "tmpfs", str(folder)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        yield folder, _limit_file_size
        return
    try:
        yield folder, None
    finally:
        subprocess.run(["umount", str(folder)], check=True)


@pytest.fixture(scope="session")
def recipe_checkpoint(tmp_path_factory):
    """`recipe_checkpoint(variant)`: the prefix of the rebuilt recipe checkpoint
    ("occ": full model, "noocc": fpn), written once per session in the authors' format."""
    prefixes = {}

    def prefix(variant):
        if variant not in prefixes:
            folder = tmp_path_factory.mktemp(f"recipe-{variant}")
            prefixes[variant] = recipe.write_recipe_checkpoint(str(folder / f"pwoc3d-{variant}"), variant)
        return prefixes[variant]

    return prefix


@pytest.fixture(scope="session")
def recipe_model(recipe_checkpoint):
    """`recipe_model(variant)`: the recipe checkpoint of `variant` loaded once per session (float32).

    Shared by every test that only calls it: a test that changes a model
    loads its own."""
    from pwoc3d_keras.models import load_pwoc3d

    models = {}

    def model(variant):
        if variant not in models:
            models[variant] = load_pwoc3d(recipe_checkpoint(variant), dtype_policy="float32")
        return models[variant]

    return model


@pytest.fixture(scope="session")
def onnx_file(recipe_checkpoint, tmp_path_factory):
    """The float32 ONNX export of the recipe checkpoint's full model (tf2onnx takes minutes: made once)."""
    from pwoc3d_keras.export import export_pwoc3d

    return export_pwoc3d(recipe_checkpoint("occ"), tmp_path_factory.mktemp("onnx") / "pwoc3d.onnx", format="onnx",
                         verbose=False)


@pytest.fixture(scope="session")
def recipe_scenes():
    """Scene name -> its four images, a batch of one keyed by IMAGE_KEYS (PNG / 255)."""
    return {scene: recipe.scene_images(scene) for scene in recipe.SCENES}


@pytest.fixture(scope="session")
def recipe_reference():
    """The reference arrays of the recipe fixture (see tests/models/recipe.py)."""
    return recipe.reference_outputs()
