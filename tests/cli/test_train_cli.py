"""`pwoc3d train`: a tiny run end to end writes the table, pictures, log and best weights."""

import functools

import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.cli import train as train_cli
from pwoc3d_keras.training import trainer


def test_tiny_run_writes_everything(tmp_path, monkeypatch, capsys):
    # Eager steps: compiling the full model costs minutes on a CPU, and the
    # compiled path is covered by tests/training/test_trainer.py.
    monkeypatch.setattr(trainer, "train", functools.partial(trainer.train, run_eagerly=True))
    output = tmp_path / "run"
    argv = ["train", "--output", str(output), "--epochs", "1", "--steps-per-epoch", "1", "--batch-size", "1",
            "--variant", "basic", "--time-budget", "0"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    table = (output / "results.txt").read_text()
    assert table.splitlines()[0].split()[:3] == ["method", "EPE", "D1"]
    assert "PWOC-3D" in table and "zero motion" in table and "SF-fg %" in table
    assert "OpenCV SGBM + DIS" in table
    assert table.strip() in out
    assert (output / "best.weights.h5").is_file()
    assert (output / "training_log.csv").read_text().count("\n") == 2
    pictures = sorted(p.name for p in (output / train_cli.PICTURE_FOLDER).iterdir())
    assert "val_000_overview.png" in pictures and "val_000_error_flow.png" in pictures
    assert str(output / "best.weights.h5") in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--recipe", "imagenet"], "unknown training recipe 'imagenet'"),
        (["--recipe", "flyingthings3d", "--data-root", "/nonexistent/ft3d"], "/nonexistent/ft3d"),
        (["--recipe", "flyingthings3d"], "needs its folder"),
    ],
)
def test_bad_input_exits_2(tmp_path, capsys, argv, message):
    assert main(["train", "--output", str(tmp_path / "run"), *argv]) == 2
    assert message in capsys.readouterr().err
