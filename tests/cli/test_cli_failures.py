"""How `pwoc3d` fails (issue 11): a full disk exits 1 with the file named, damaged or foreign weights and bad
outputs exit 2 before any model runs, a killed export's temporaries are swept, outputs get plain modes."""

import os
import re
import stat
import subprocess
import sys
import textwrap

import cv2
import keras
import numpy as np
import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.io.atomic import TEMPORARY_PREFIX
from pwoc3d_keras.io.flo import write_flo
from pwoc3d_keras.io.folder_lock import folder_lock
from pwoc3d_keras.training.callbacks import save_network_weights
from small_networks import small_model


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """Random-init weights of a small network (tests/small_networks.py)."""
    path = tmp_path_factory.mktemp("weights") / "basic.weights.h5"
    save_network_weights(small_model("basic"), path)
    return path


def _damaged(weights, folder, damage):
    """A copy of `weights` truncated, bit-flipped in its HDF5 structure, or not HDF5 at all."""
    data = bytearray(weights.read_bytes())
    if damage == "truncated":
        data = data[:96]
    elif damage == "bit_flipped":
        for i in range(512, 4096, 61):
            data[i] ^= 0xFF
    else:
        data = bytearray(b"<html>404 Not Found</html>")
    path = folder / f"{damage}.weights.h5"
    path.write_bytes(bytes(data))
    return path


@pytest.fixture
def images(tmp_path):
    paths = []
    for name in ("left_t0", "right_t0", "left_t1", "right_t1"):
        paths.append(str(tmp_path / f"{name}.png"))
        cv2.imwrite(paths[-1], np.full((64, 64, 3), 128, np.uint8))
    return paths


def _foreign_keras(folder):
    path = folder / "classifier.keras"
    keras.Sequential([keras.layers.Dense(3)], name="classifier").save(path)
    return path


@pytest.mark.multibackend
@pytest.mark.parametrize("damage", ["truncated", "bit_flipped", "not_hdf5"])
def test_damaged_weights_exit_2_naming_the_file(tmp_path, capsys, weights, images, damage):
    path = _damaged(weights, tmp_path, damage)
    assert main(["predict", str(path), *images, "-o", str(tmp_path / "out")]) == 2
    assert main(["evaluate", str(path), "--dataset", "synthetic", "--limit", "1"]) == 2
    errors = capsys.readouterr().err.splitlines()
    assert len(errors) == 2
    for line in errors:
        assert f"error: {path} is not a readable Keras weights file (.weights.h5)" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.multibackend
def test_a_keras_model_of_another_network_exits_2(tmp_path, capsys, images):
    path = _foreign_keras(tmp_path)
    assert main(["predict", str(path), *images, "-o", str(tmp_path / "out")]) == 2
    assert main(["evaluate", str(path), "--dataset", "synthetic", "--limit", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count(f"{path} holds a Keras model 'classifier' (Sequential, 1 layers), not PWOC-3D") == 2


@pytest.mark.multibackend
def test_an_output_that_is_a_file_exits_2_before_the_model_is_read(tmp_path, capsys, weights, images):
    taken = tmp_path / "results"
    taken.write_text("not a folder")
    # Damaged weights would fail too: the output is what is reported, so it was checked first.
    damaged = _damaged(weights, tmp_path, "truncated")
    assert main(["predict", str(damaged), *images, "-o", str(taken)]) == 2
    assert main(["predict", str(damaged), *images, "-o", str(tmp_path / "out"),
                 "--kitti-submission", str(taken / "sub")]) == 2
    assert main(["train", "--output", str(taken), "--weights", str(damaged)]) == 2
    assert main(["convert", str(damaged), "-o", str(taken / "model.weights.h5")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"pwoc3d predict: error: -o {taken} is not a folder"
    assert err[1] == f"pwoc3d predict: error: --kitti-submission {taken / 'sub'} is not a folder: {taken} is a file"
    assert err[2] == f"pwoc3d train: error: training output {taken} is not a folder"
    assert err[3].startswith(f"pwoc3d convert: error: the folder of -o {taken} is not a folder")
    assert sorted(os.listdir(tmp_path)) == sorted(["results", "truncated.weights.h5", *map(os.path.basename, images)])


@pytest.mark.multibackend
@pytest.mark.large_under("jax")
def test_a_truncated_backup_names_itself_and_what_to_delete(tmp_path, capsys, weights):
    """Issue 11's repro: a backup that Keras' BackupAndRestore wrote in place, cut short by a kill."""
    run = tmp_path / "run"
    (run / "backup").mkdir(parents=True)
    (run / "backup" / "training_metadata.json").write_text('{"epoch": 1, "batch": 0}')
    truncated = run / "backup" / "latest.weights.h5"
    truncated.write_bytes(weights.read_bytes()[:1000000])
    argv = ["train", "--output", str(run), "--variant", "basic", "--epochs", "2", "--steps-per-epoch", "1",
            "--batch-size", "1", "--time-budget", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pwoc3d train: error: no usable backup in {run / 'backup'}: {truncated} is not a "
                          f"readable backup of the training state")
    assert err.rstrip().endswith(f"Delete {run / 'backup'} to train this run again from its first epoch (its "
                                 f"training log and best weights then start over)")


@pytest.mark.multibackend
def test_a_flo_given_to_visualize_is_called_a_flo(tmp_path, capsys):
    write_flo(tmp_path / "frame.flo", np.zeros((8, 8, 2), np.float32))
    assert main(["visualize", str(tmp_path / "frame.flo"), "-o", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (f"pwoc3d visualize: error: {tmp_path / 'frame.flo'}: holds 2 channels, "
                                       f"a .flo (u, v), not a .sfl (u, v, d0, d1)\n")


@pytest.mark.large
def test_a_full_disk_exits_1_naming_the_file_and_leaves_nothing(tmp_path, full_disk, weights):
    """Convert and export onto a full disk, then export onto free space; the child's umask is 022."""
    disk, preexec_fn = full_disk
    free = tmp_path / "free"
    code = textwrap.dedent(f"""
        import os
        os.umask(0o022)
        from pwoc3d_keras.cli import main
        for argv in (["convert", {str(weights)!r}, "-o", {str(disk / "out.weights.h5")!r}],
                     ["export", {str(weights)!r}, "-o", {str(disk / "model.keras")!r}, "--format", "keras"],
                     ["export", {str(weights)!r}, "-o", {str(free / "model.keras")!r}, "--format", "keras"]):
            print("exit", main(argv), flush=True)
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, preexec_fn=preexec_fn,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    # Export's progress bar ends its lines with carriage returns only.
    assert re.findall(r"exit (\d)", result.stdout) == ["1", "1", "0"]
    assert f"pwoc3d convert: error: cannot write {disk / 'out.weights.h5'}: " in result.stderr
    assert f"pwoc3d export: error: cannot write {disk / 'model.keras'}: " in result.stderr
    assert "Traceback" not in result.stderr
    assert os.listdir(disk) == []
    assert stat.S_IMODE(os.stat(free / "model.keras").st_mode) == 0o644


@pytest.mark.large
def test_a_killed_export_leaves_temporaries_the_next_export_removes(tmp_path, weights):
    models = tmp_path / "models"
    code = textwrap.dedent(f"""
        import os, signal
        from pwoc3d_keras.export.paths import atomic_directory
        from pwoc3d_keras.io.atomic import atomic_path
        with atomic_path({str(models / "pwoc3d.onnx")!r}):
            with atomic_directory({str(models / "pwoc3d" / "1")!r}) as folder:
                open(os.path.join(folder, "saved_model.pb"), "wb").close()
                os.kill(os.getpid(), signal.SIGKILL)
    """)
    killed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr
    left = sorted(os.listdir(models)) + sorted(os.listdir(models / "pwoc3d"))
    assert [name.startswith(TEMPORARY_PREFIX) for name in left] == [True, False, True], left
    assert main(["export", str(weights), "-o", str(models / "pwoc3d.keras"), "--format", "keras"]) == 0
    assert main(["export", str(weights), "-o", str(models / "pwoc3d" / "2.keras"), "--format", "keras"]) == 0
    assert sorted(os.listdir(models)) == ["pwoc3d", "pwoc3d.keras"]
    assert os.listdir(models / "pwoc3d") == ["2.keras"]


@pytest.mark.multibackend
def test_a_folder_another_process_writes_into_exits_2_and_is_left_alone(tmp_path, capsys, weights, images):
    """The lock is the folder's own (io/folder_lock.py); here this process holds it, as a second run would find it."""
    busy = tmp_path / "busy"
    with folder_lock(busy, "the test"):
        assert main(["train", "--output", str(busy), "--variant", "basic", "--epochs", "1",
                     "--steps-per-epoch", "1", "--batch-size", "1", "--time-budget", "0"]) == 2
        assert main(["predict", str(weights), *images, "-o", str(busy)]) == 2
        assert main(["export", str(weights), "-o", str(busy / "model.keras"), "--format", "keras"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert [line.split(": error: ")[0] for line in err] == ["pwoc3d train", "pwoc3d predict", "pwoc3d export"]
    assert all(f"{busy} is in use: process {os.getpid()} is writing there" in line for line in err)
    assert os.listdir(busy) == []


@pytest.mark.multibackend
def test_a_frame_too_large_for_the_memory_exits_2_with_a_scale_that_fits(tmp_path, capsys, weights, images,
                                                                         monkeypatch):
    from pwoc3d_keras.inference import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 0)
    assert main(["predict", str(weights), *images, "-o", str(tmp_path / "out")]) == 2
    assert "a frame of 64x64 would need about" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
