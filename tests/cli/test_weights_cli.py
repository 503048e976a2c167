"""`pwoc3d weights list/download` in a subprocess against a loopback server; names in other commands."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import keras

from pwoc3d_keras.cli import main
from pwoc3d_keras.cli.tensorflow_logs import START_UP_MARKERS
from pwoc3d_keras.models import load_pwoc3d
from pwoc3d_keras.models.pretrained import TEST_BASE_URL_VARIABLE
from weights_server import WeightsServer, write_published_zips

pytestmark = pytest.mark.large

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def served(recipe_checkpoint, tmp_path_factory):
    return write_published_zips(tmp_path_factory.mktemp("served"), recipe_checkpoint)


def _pwoc3d(*args, keras_home, server):
    env = {key: value for key, value in os.environ.items() if key != "TF_CPP_MIN_LOG_LEVEL"}
    env.update(server.environment(), KERAS_HOME=str(keras_home))
    result = subprocess.run([sys.executable, "-m", "pwoc3d_keras.cli", *args], cwd=REPO_ROOT, env=env,
                            capture_output=True, text=True, timeout=600)
    for marker in START_UP_MARKERS:
        assert marker.decode() not in result.stderr
    return result


def _cached_lines(stdout):
    return [line.strip() for line in stdout.splitlines() if line.strip().startswith("cached:")]


def test_list_download_list_then_convert_offline(served, tmp_path, monkeypatch):
    home = tmp_path / "keras-home"
    cache = home / "models" / "pwoc3d"
    with WeightsServer(served) as server:
        downloaded = _pwoc3d("weights", "download", "kitti", keras_home=home, server=server)
        assert downloaded.returncode == 0, downloaded.stderr
        assert server.requests == ["/pwoc3d-kitti.zip"]
    assert f"kitti: converted to {cache / 'pwoc3d-kitti.weights.h5'}" in downloaded.stdout
    listed = _pwoc3d("weights", "list", keras_home=home, server=server)
    assert listed.returncode == 0, listed.stderr
    assert f"cache folder: {cache}" in listed.stdout
    assert f"{server.base_url}/pwoc3d-kitti.zip" in listed.stdout
    assert f"{server.base_url}/pwoc3d-ft3d.zip" in listed.stdout
    assert _cached_lines(listed.stdout) == [f"cached: yes, {cache / 'pwoc3d-kitti.weights.h5'}"] + ["cached: no"] * 3

    # In this process, with the server gone: the name works in `pwoc3d convert`.
    monkeypatch.setenv("KERAS_HOME", str(home))
    monkeypatch.setenv(TEST_BASE_URL_VARIABLE, server.base_url)
    output = tmp_path / "pwoc3d-kitti.keras"
    assert main(["convert", "kitti", "-o", str(output)]) == 0
    for a, b in zip(load_pwoc3d(output).weights, load_pwoc3d(cache / "pwoc3d-kitti.weights.h5").weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(a), keras.ops.convert_to_numpy(b))


def test_offline_download_exits_1_naming_the_url_cache_and_manual_route(served, tmp_path):
    server = WeightsServer(served)
    server.stop()
    home = tmp_path / "keras-home"
    result = _pwoc3d("weights", "download", "ft3d", keras_home=home, server=server)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("pwoc3d weights: error: cannot download the PWOC-3D 'ft3d' weights from "
                                    f"{server.base_url}/pwoc3d-ft3d.zip")
    assert str(home / "models" / "pwoc3d") in result.stderr
    assert "pwoc3d convert" in result.stderr
    assert not (home / "models" / "pwoc3d" / "pwoc3d-ft3d.weights.h5").exists()


def test_an_unknown_name_exits_2_listing_the_names(capsys):
    assert main(["weights", "download", "kitty"]) == 2
    assert "kitti, kitti-noocc, ft3d, ft3d-noocc" in capsys.readouterr().err
