"""`--precision` on predict, evaluate, train and export: parsed, defaulted, refused where unsupported."""

import os

import pytest

from pwoc3d_keras.cli import build_parser, dtype_policy, main
from pwoc3d_keras.constants import PRECISIONS
from pwoc3d_keras.models import load_pwoc3d
from pwoc3d_keras.models import precision as precision_module

COMMANDS = {
    "predict": ["predict", "weights.keras", "a.png", "-o", "out"],
    "evaluate": ["evaluate", "weights.keras", "--dataset", "synthetic"],
    "train": ["train"],
    "export": ["export", "weights.keras", "-o", "out"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_precision_is_parsed_and_defaults_to_float32(command):
    parser = build_parser()
    assert parser.parse_args(COMMANDS[command]).precision == "float32"
    for precision in ("float32", "bfloat16", "float16"):
        assert parser.parse_args(COMMANDS[command] + ["--precision", precision]).precision == precision


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_an_unknown_precision_is_a_usage_error(command, capsys):
    with pytest.raises(SystemExit) as exit:
        build_parser().parse_args(COMMANDS[command] + ["--precision", "mixed_bfloat16"])
    assert exit.value.code == 2
    assert "invalid choice: 'mixed_bfloat16'" in capsys.readouterr().err


@pytest.mark.large
def test_bfloat16_onnx_is_refused_before_anything_is_written(recipe_checkpoint, tmp_path, capsys):
    output = tmp_path / "pwoc3d.onnx"
    assert main(["export", recipe_checkpoint("occ"), "-o", str(output), "--format", "onnx",
                 "--precision", "bfloat16"]) == 2
    error = capsys.readouterr().err
    assert "ONNX export computes in float32 or float16" in error and "'mixed_bfloat16'" in error
    assert os.listdir(tmp_path) == []


@pytest.mark.large
def test_a_keras_export_keeps_the_precision(recipe_checkpoint, tmp_path):
    output = tmp_path / "pwoc3d.keras"
    assert main(["export", recipe_checkpoint("noocc"), "-o", str(output), "--format", "keras",
                 "--precision", "bfloat16"]) == 0
    assert load_pwoc3d(output).pwoc3d_config.dtype_policy == "mixed_bfloat16"
    assert load_pwoc3d(output, dtype_policy="float32").pwoc3d_config.dtype_policy == "float32"


@pytest.mark.parametrize("precision, runs_here, warned", [
    ("bfloat16", True, True),
    ("bfloat16", False, False),   # an export runs elsewhere
    ("float32", True, False),
    ("float16", True, False),
])
def test_bfloat16_on_a_cpu_without_it_warns_once(monkeypatch, capsys, precision, runs_here, warned):
    monkeypatch.setattr(precision_module, "slow_bfloat16_reason", lambda: "bfloat16 is slow here")
    args = build_parser().parse_args(COMMANDS["predict"] + ["--precision", precision])
    assert dtype_policy(args, runs_here) == PRECISIONS[precision]
    expected = "pwoc3d: warning: bfloat16 is slow here\n" if warned else ""
    assert capsys.readouterr().err == expected
