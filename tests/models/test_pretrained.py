"""Published weights by name, fetched for real over HTTP from a loopback server.

The server serves zips holding the recipe checkpoints (in the authors' format)
inside a subfolder; `KERAS_HOME` points at a fresh folder per test.
"""

import numpy as np
import pytest

import keras

from pwoc3d_keras.errors import CheckpointError, DownloadError, PWOC3DError
from pwoc3d_keras.models import load_pwoc3d
from pwoc3d_keras.models.pretrained import FT3D_URL, KITTI_URL, TEST_BASE_URL_VARIABLE, cache_folder
from weights_server import cache_files, serve, write_published_zips

pytestmark = pytest.mark.large


@pytest.fixture(scope="module")
def served(recipe_checkpoint, tmp_path_factory):
    return write_published_zips(tmp_path_factory.mktemp("served"), recipe_checkpoint)


@pytest.fixture(scope="module")
def direct(recipe_checkpoint):
    """The weights of each recipe checkpoint loaded straight from its files, by variant."""
    return {
        variant: [keras.ops.convert_to_numpy(w) for w in load_pwoc3d(recipe_checkpoint(variant)).weights]
        for variant in ("occ", "noocc")
    }


@pytest.fixture
def keras_home(tmp_path, monkeypatch):
    monkeypatch.setenv("KERAS_HOME", str(tmp_path / "keras-home"))
    return tmp_path / "keras-home"


def _assert_weights_equal(model, expected):
    assert len(model.weights) == len(expected)
    for weight, array in zip(model.weights, expected):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(weight), array, err_msg=weight.path)


def test_download_converts_once_then_loads_offline(served, direct, keras_home, monkeypatch):
    with serve(served, monkeypatch) as server:
        model = load_pwoc3d("kitti")
        assert server.requests == ["/pwoc3d-kitti.zip"]
    assert cache_folder() == keras_home / "models" / "pwoc3d"
    assert model.pwoc3d_config.variant == "full"
    _assert_weights_equal(model, direct["occ"])
    assert cache_files() == ["pwoc3d-kitti.weights.h5", "pwoc3d-kitti.zip"]

    # The server is gone: both come from the cache (the -noocc one from the cached zip).
    _assert_weights_equal(load_pwoc3d("kitti"), direct["occ"])
    noocc = load_pwoc3d("kitti-noocc")
    assert noocc.pwoc3d_config.variant == "fpn"
    _assert_weights_equal(noocc, direct["noocc"])
    assert server.requests == ["/pwoc3d-kitti.zip"]
    assert cache_files() == ["pwoc3d-kitti-noocc.weights.h5", "pwoc3d-kitti.weights.h5", "pwoc3d-kitti.zip"]


def test_broken_downloads_leave_no_cache_and_a_retry_succeeds(served, direct, keras_home, monkeypatch):
    for mode, reason in (("interrupted", "incomplete"), ("truncated", "not a complete zip")):
        with serve(served, monkeypatch, mode) as server:
            with pytest.raises(DownloadError, match=reason) as raised:
                load_pwoc3d("ft3d")
            assert server.requests == ["/pwoc3d-ft3d.zip"]
        assert f"{server.base_url}/pwoc3d-ft3d.zip" in str(raised.value), mode
        assert cache_files() == [], mode
    with serve(served, monkeypatch):
        _assert_weights_equal(load_pwoc3d("ft3d"), direct["occ"])
    assert cache_files() == ["pwoc3d-ft3d.weights.h5", "pwoc3d-ft3d.zip"]


def test_offline_error_names_the_url_the_cache_and_the_manual_route(served, keras_home, monkeypatch):
    server = serve(served, monkeypatch)
    server.stop()
    with pytest.raises(DownloadError) as raised:
        load_pwoc3d("kitti")
    message = str(raised.value)
    assert isinstance(raised.value, PWOC3DError)
    for part in (f"{server.base_url}/pwoc3d-kitti.zip", str(keras_home / "models" / "pwoc3d"),
                 "pwoc3d-kitti.zip", "by hand", "pwoc3d convert",
                 str(keras_home / "models" / "pwoc3d" / "pwoc3d-kitti.weights.h5")):
        assert part in message
    assert cache_files() == []


def test_authors_urls_unless_the_test_variable_is_set(keras_home, monkeypatch):
    monkeypatch.delenv(TEST_BASE_URL_VARIABLE, raising=False)
    from pwoc3d_keras.models.pretrained import PRETRAINED, download_url

    assert [download_url(PRETRAINED[name]) for name in ("kitti", "kitti-noocc", "ft3d", "ft3d-noocc")] == [
        KITTI_URL, KITTI_URL, FT3D_URL, FT3D_URL]
    assert KITTI_URL == "https://cloud.dfki.de/owncloud/index.php/s/DEqe5SQCxSGWRkQ/download"
    assert FT3D_URL == "https://cloud.dfki.de/owncloud/index.php/s/yjFg74FtrLaxZ8j/download"


def test_a_zip_without_the_checkpoint_names_what_it_holds(served, keras_home, monkeypatch):
    with serve(served, monkeypatch), pytest.raises(CheckpointError, match=r"its checkpoints: data/pwoc3d-ft3d\.index"):
        load_pwoc3d("ft3d-noocc")
    assert cache_files() == []


def test_a_corrupt_zip_in_the_cache_is_named_not_deleted(keras_home, monkeypatch):
    monkeypatch.setenv(TEST_BASE_URL_VARIABLE, "http://127.0.0.1:9")
    cache_folder().mkdir(parents=True)
    (cache_folder() / "pwoc3d-kitti.zip").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(DownloadError, match=f"{cache_folder() / 'pwoc3d-kitti.zip'} is not a complete zip"):
        load_pwoc3d("kitti")
    assert cache_files() == ["pwoc3d-kitti.zip"]


def test_an_existing_path_wins_over_a_name(tmp_path, keras_home, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "kitti").mkdir()
    with pytest.raises(CheckpointError, match="no TensorFlow checkpoint found in folder kitti"):
        load_pwoc3d("kitti")
    with pytest.raises(FileNotFoundError, match="kitti, kitti-noocc, ft3d, ft3d-noocc"):
        load_pwoc3d("kitty")
    assert cache_files() == []
