"""`pwoc3d synthesize`: synthetic scenes on disk as stereo sequences, which self-supervised training then reads."""

import functools

import numpy as np
import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.synthetic import SyntheticScenes
from pwoc3d_keras.io.images import read_image
from pwoc3d_keras.training import report, trainer
from small_networks import SMALL_WIDTH


def test_it_writes_each_scene_as_a_two_frame_stereo_sequence(tmp_path, capsys):
    output = tmp_path / "scenes"
    assert main(["synthesize", str(output), "--scenes", "2", "--size", "64", "128", "--seed", "4",
                 "--option", "illumination_change=0"]) == 0
    assert "2 scenes of 64x128 written" in capsys.readouterr().out
    scenes = SyntheticScenes(2, 64, 128, seed=4, illumination_change=0)
    assert sorted(p.name for p in output.iterdir()) == scenes.names
    for name, sample in zip(scenes.names, scenes):
        for key in IMAGE_KEYS:
            camera, time = key.split("_t")
            image = read_image(output / name / camera / f"{time}.png")
            np.testing.assert_allclose(image, sample[key], atol=1 / 510 + 1e-6)


def _exit_status(argv):
    """`main`'s status, also where argparse refuses an argument (it exits)."""
    try:
        return main(argv)
    except SystemExit as exit:
        return exit.code


@pytest.mark.parametrize("argv, message", [
    (["--option", "no_such_option=1"], "unknown scene option"),
    (["--option", "texture_contrast=(0.1"], "is not a number, tuple"),
    (["--seed", "1000000"], "held-out synthetic scenes' seed"),
])
def test_bad_requests_exit_2_naming_the_fault(tmp_path, capsys, argv, message):
    assert _exit_status(["synthesize", str(tmp_path / "out"), "--scenes", "1", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_folder_with_files_is_refused(tmp_path, capsys):
    (tmp_path / "kept.txt").write_text("mine")
    assert main(["synthesize", str(tmp_path), "--scenes", "1"]) == 2
    assert "is not empty" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.txt"]


def test_self_supervised_training_on_the_written_folder_reports_the_photometric_error(tmp_path, monkeypatch,
                                                                                        capsys):
    """The documented command end to end on a small network: held-out frames, a photometric table, pictures."""
    monkeypatch.setattr(trainer, "train", functools.partial(trainer.train, run_eagerly=True, width=SMALL_WIDTH))
    scenes = tmp_path / "scenes"
    assert main(["synthesize", str(scenes), "--scenes", "12", "--size", "64", "128"]) == 0
    output = tmp_path / "run"
    assert main(["train", "--recipe", "self-supervised", "--data-root", str(scenes), "--output", str(output),
                 "--epochs", "2", "--steps-per-epoch", "1", "--time-budget", "0"]) == 0
    table = (output / report.RESULTS_FILE).read_text()
    assert "no ground truth" in table and "census right_t0" in table
    rows = {line.split()[0]: line.split()[-6:] for line in table.splitlines()[2:]}
    assert set(rows) == {"PWOC-3D", "zero"}
    assert all(0.0 <= float(value) <= 1.0 for values in rows.values() for value in values)
    assert table.strip() in capsys.readouterr().out
    pictures = sorted(p.name for p in (output / report.PICTURE_FOLDER).iterdir())
    assert "val_000_overview.png" in pictures and "val_000_flow.png" in pictures
    assert not any(name.startswith("val_000_error") for name in pictures)
    log = (output / "training_log.csv").read_text().splitlines()
    assert log[0].split(",") == ["epoch", "loss", "val_loss"] and len(log) == 2
