"""`pwoc3d train`: a tiny run end to end writes the table, pictures, log and best weights, as `train()` does."""

import functools
import os

import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.training import report, trainer

TINY_RUN = ["--epochs", "1", "--steps-per-epoch", "1", "--batch-size", "1", "--variant", "basic", "--time-budget", "0"]


def _files(folder):
    """Every file below `folder` by its path relative to it, TensorBoard's event files by their folder."""
    found = []
    for root, _, names in os.walk(folder):
        for name in names:
            relative = os.path.relpath(os.path.join(root, name), folder)
            found.append(os.path.dirname(relative) + "/events" if "tfevents" in name else relative)
    return sorted(found)


@pytest.fixture
def eager_train(monkeypatch):
    # Eager steps: compiling the full model costs minutes on a CPU, and the
    # compiled path is covered by tests/training/test_trainer.py.
    monkeypatch.setattr(trainer, "train", functools.partial(trainer.train, run_eagerly=True))


@pytest.mark.extra_large
def test_tiny_run_writes_everything(tmp_path, eager_train, capsys):
    output = tmp_path / "run"
    assert main(["train", "--output", str(output), *TINY_RUN]) == 0
    out = capsys.readouterr().out
    table = (output / report.RESULTS_FILE).read_text()
    assert table.splitlines()[0].split()[:3] == ["method", "EPE", "D1"]
    assert "PWOC-3D" in table and "zero motion" in table and "SF-fg %" in table
    assert "OpenCV SGBM + DIS" in table
    assert table.strip() in out
    assert (output / "best.weights.h5").is_file()
    assert (output / "training_log.csv").read_text().count("\n") == 2
    pictures = sorted(p.name for p in (output / report.PICTURE_FOLDER).iterdir())
    assert "val_000_overview.png" in pictures and "val_000_error_flow.png" in pictures
    assert str(output / "best.weights.h5") in out


@pytest.mark.extra_large
def test_the_python_api_writes_and_returns_what_the_command_prints(tmp_path, eager_train, capsys):
    assert main(["train", "--output", str(tmp_path / "cli"), *TINY_RUN]) == 0
    printed = capsys.readouterr().out
    result = trainer.train(output_dir=str(tmp_path / "api"), epochs=1, steps_per_epoch=1, batch_size=1,
                           variant="basic", verbose=0)
    assert _files(tmp_path / "api") == _files(tmp_path / "cli")
    assert result.table == (tmp_path / "api" / report.RESULTS_FILE).read_text().strip()
    # The same lines but the figures, which two trainings need not repeat to the last digit.
    paths = result.summary().removeprefix(result.table).replace(str(tmp_path / "api"), str(tmp_path / "cli"))
    assert paths in printed
    assert result.table.splitlines()[0] in printed
    assert sorted(os.path.basename(p) for p in result.pictures) == sorted(os.listdir(tmp_path / "api" / "pictures"))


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
