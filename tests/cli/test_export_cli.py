"""`pwoc3d export`: refuses to clobber or to run without weights, writes whole outputs."""

import os

import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.models import load_pwoc3d

pytestmark = pytest.mark.large


@pytest.fixture(scope="module")
def prefix(recipe_checkpoint):
    return recipe_checkpoint("occ")


def test_existing_file_is_kept_without_overwrite(prefix, tmp_path, capsys):
    output = tmp_path / "pwoc3d.keras"
    output.write_bytes(b"user's file")
    assert main(["export", prefix, "-o", str(output), "--format", "keras"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert output.read_bytes() == b"user's file"
    assert os.listdir(tmp_path) == ["pwoc3d.keras"]


def test_existing_savedmodel_folder_is_kept_without_overwrite(prefix, tmp_path, capsys):
    output = tmp_path / "1"
    output.mkdir()
    (output / "saved_model.pb").write_bytes(b"user's model")
    assert main(["export", prefix, "-o", str(output)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert os.listdir(output) == ["saved_model.pb"]
    assert (output / "saved_model.pb").read_bytes() == b"user's model"


def test_missing_weights_exit_2_and_create_nothing(tmp_path, capsys):
    missing = tmp_path / "nowhere" / "pwoc3d-kitti"
    output = tmp_path / "out" / "1"
    assert main(["export", str(missing), "-o", str(output)]) == 2
    assert str(missing) in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_a_folder_is_refused_as_a_file_output(prefix, tmp_path, capsys):
    output = tmp_path / "pwoc3d.keras"
    output.mkdir()
    assert main(["export", prefix, "-o", str(output), "--format", "keras", "--overwrite"]) == 2
    assert "folder" in capsys.readouterr().err
    assert output.is_dir() and os.listdir(output) == []


def test_success_writes_the_file_and_overwrite_replaces_it(prefix, tmp_path, capsys):
    output = tmp_path / "pwoc3d.keras"
    output.write_bytes(b"old")
    assert main(["export", prefix, "-o", str(output), "--format", "keras", "--overwrite"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert os.listdir(tmp_path) == ["pwoc3d.keras"]
    assert load_pwoc3d(output).pwoc3d_config.variant == "full"
