"""`pwoc3d convert`: authors' checkpoint in, Keras weights or model out."""

import subprocess
import sys

import numpy as np
import pytest

import keras

from pwoc3d_keras.cli import main
from pwoc3d_keras.models import load_pwoc3d

pytestmark = pytest.mark.large


@pytest.fixture(scope="module")
def prefix(recipe_checkpoint):
    return recipe_checkpoint("occ")


@pytest.mark.parametrize("suffix", [".weights.h5", ".keras"])
def test_converted_weights_equal_the_checkpoint(prefix, tmp_path, suffix):
    output = tmp_path / f"pwoc3d{suffix}"
    assert main(["convert", prefix, "-o", str(output)]) == 0
    assert [p.name for p in tmp_path.iterdir()] == [output.name]
    direct, converted = load_pwoc3d(prefix), load_pwoc3d(output)
    assert converted.pwoc3d_config.variant == "full"
    for a, b in zip(direct.weights, converted.weights):
        np.testing.assert_array_equal(keras.ops.convert_to_numpy(a), keras.ops.convert_to_numpy(b))


def test_existing_output_is_kept_without_overwrite(prefix, tmp_path, capsys):
    output = tmp_path / "model.weights.h5"
    output.write_bytes(b"user's file")
    assert main(["convert", prefix, "-o", str(output)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert output.read_bytes() == b"user's file"
    assert main(["convert", prefix, "-o", str(output), "--overwrite"]) == 0
    assert output.stat().st_size > 1_000_000


def test_bad_inputs_exit_2_and_write_nothing(tmp_path, capsys):
    assert main(["convert", str(tmp_path / "missing"), "-o", str(tmp_path / "a.keras")]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "missing"), "-o", str(tmp_path / "a.h5")]) == 2
    assert ".weights.h5 or .keras" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_console_script_help():
    result = subprocess.run(
        [sys.executable, "-m", "pwoc3d_keras.cli", "convert", "--help"],
        capture_output=True, text=True, check=True,
    )
    assert "authors' TensorFlow 2" in result.stdout
