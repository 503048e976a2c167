"""Numeric flags are refused at parse time, naming the flag: no nan, inf, zero or negative where none makes sense."""

import pytest

from pwoc3d_keras.cli import build_parser

TRAIN = ["train"]
PREDICT = ["predict", "weights.keras", "folder", "-o", "out"]
EVALUATE = ["evaluate", "weights.keras", "--dataset", "synthetic"]
EXPORT = ["export", "weights.keras", "-o", "out.onnx"]


@pytest.mark.parametrize(
    "argv, flag, value",
    [
        (TRAIN, "--time-budget", "nan"),
        (TRAIN, "--time-budget", "inf"),
        (TRAIN, "--time-budget", "-1"),
        (TRAIN, "--time-budget", "ten"),
        (TRAIN, "--epochs", "0"),
        (TRAIN, "--epochs", "-3"),
        (TRAIN, "--epochs", "2.5"),
        (TRAIN, "--steps-per-epoch", "0"),
        (TRAIN, "--batch-size", "0"),
        (PREDICT, "--batch-size", "0"),
        (PREDICT, "--scale", "0"),
        (PREDICT, "--scale", "1.5"),
        (PREDICT, "--scale", "nan"),
        (PREDICT, "--max-pixels", "0"),
        (EVALUATE, "--limit", "0"),
        (EXPORT, "--opset", "-17"),
    ],
)
def test_a_bad_value_is_a_usage_error_naming_the_flag(capsys, argv, flag, value):
    with pytest.raises(SystemExit) as exit:
        build_parser().parse_args([*argv, flag, value])
    assert exit.value.code == 2
    assert f"argument {flag}: expected a" in capsys.readouterr().err


def test_good_values_parse():
    args = build_parser().parse_args([*TRAIN, "--time-budget", "0", "--epochs", "3", "--batch-size", "2"])
    assert (args.time_budget, args.epochs, args.batch_size) == (0.0, 3, 2)
    assert build_parser().parse_args([*TRAIN, "--time-budget", "2.5"]).time_budget == 2.5
    assert build_parser().parse_args([*TRAIN, "--occlusion-loss", "0.1"]).occlusion_loss == 0.1
    assert build_parser().parse_args(TRAIN).occlusion_loss is None
