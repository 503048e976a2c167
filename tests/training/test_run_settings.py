"""A run folder knows its settings: a resume with other ones stops naming each; a staged run extends its last stage."""

import csv
import dataclasses
import json
import os
import shutil

import pytest

from pwoc3d_keras.errors import FormatError, PWOC3DError
from pwoc3d_keras.training import callbacks as run_callbacks
from pwoc3d_keras.training.recipes import get_recipe
from pwoc3d_keras.training.run_settings import SETTINGS_FILE
from pwoc3d_keras.training.trainer import STAGE_ONE_FOLDER, train
from small_networks import SMALL_WIDTH

# Not multibackend: what is checked is the run folder's file, the same on every
# backend (and a run to make one costs 40 s under JAX).

TINY = get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 1), batch_size=1, steps_per_epoch=1)
COMMON = dict(recipe=TINY, variant="basic", width=SMALL_WIDTH, verbose=0, run_eagerly=True, evaluate=False)


def _log_epochs(folder):
    with open(folder / run_callbacks.TRAINING_LOG) as f:
        return [int(row["epoch"]) for row in csv.DictReader(f)]


def _snapshot(folder):
    """{path: (size, mtime)} of every file below `folder`."""
    found = {}
    for root, _, names in os.walk(folder):
        for name in names:
            stat = os.stat(os.path.join(root, name))
            found[os.path.join(root, name)] = (stat.st_size, stat.st_mtime_ns)
    return found


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A one-epoch run of the tiny recipe."""
    folder = tmp_path_factory.mktemp("run")
    train(output_dir=str(folder), epochs=1, **COMMON)
    return folder


def test_the_settings_are_written_when_the_run_starts(finished_run):
    settings = json.loads((finished_run / SETTINGS_FILE).read_text())
    assert settings["variant"] == "basic" and settings["width"] == SMALL_WIDTH
    assert settings["batch_size"] == 1 and settings["precision"] == "float32" and settings["distribute"] == "none"


@pytest.mark.parametrize("change, named", [
    (dict(variant="fpn"), "--variant: 'basic' then, 'fpn' now"),
    (dict(batch_size=2), "--batch-size: 1 then, 2 now"),
    (dict(dtype_policy="mixed_bfloat16"), "--precision: 'float32' then, 'mixed_bfloat16' now"),
])
def test_a_resume_with_another_setting_stops_naming_it_and_touches_nothing(finished_run, change, named):
    before = _snapshot(finished_run)
    with pytest.raises(PWOC3DError, match="holds a run started with other settings") as error:
        train(output_dir=str(finished_run), epochs=2, **{**COMMON, **change})
    assert named in str(error.value)
    assert "rerun with its settings" in str(error.value) and "another output folder (--output)" in str(error.value)
    assert _snapshot(finished_run) == before


def test_a_changed_flag_is_named_even_where_the_backup_is_damaged(tmp_path, finished_run):
    """The two are never confused: the settings are read before the backup."""
    folder = tmp_path / "run"
    shutil.copytree(finished_run, folder)
    for state in (folder / "backup").glob("*.state.weights.h5"):
        state.write_bytes(b"")
    with pytest.raises(PWOC3DError, match="--variant: 'basic' then, 'fpn' now"):
        train(output_dir=str(folder), epochs=2, **{**COMMON, "variant": "fpn"})
    with pytest.raises(FormatError, match="no usable backup"):
        train(output_dir=str(folder), epochs=2, **COMMON)


def test_an_unreadable_settings_file_is_named(tmp_path):
    (tmp_path / SETTINGS_FILE).write_text("{not json")
    with pytest.raises(FormatError, match=f"{tmp_path / SETTINGS_FILE} is not a readable settings file"):
        train(output_dir=str(tmp_path), epochs=1, **COMMON)


@pytest.mark.large
def test_extending_a_finished_staged_run_trains_only_the_new_epochs(tmp_path):
    recipe = dataclasses.replace(TINY, epochs=2, stage_one_epochs=1, boundary_epochs=(0,))
    common = {**COMMON, "recipe": recipe, "variant": "full", "staged": True}
    train(output_dir=str(tmp_path), epochs=2, **common)
    assert _log_epochs(tmp_path / STAGE_ONE_FOLDER) == [0] and _log_epochs(tmp_path) == [1]
    report = train(output_dir=str(tmp_path), epochs=4, **common)
    # with_epochs(4) puts the stage boundary later; the fpn stage is over all the same.
    assert _log_epochs(tmp_path / STAGE_ONE_FOLDER) == [0]
    assert _log_epochs(tmp_path) == [1, 2, 3]
    assert report.model.pwoc3d_config.variant == "full"
