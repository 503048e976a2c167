"""atomic_directory and check_output: an export is all there or not there at all."""

import os

import pytest

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.export.paths import atomic_directory, check_output


def _write_folder(folder, text):
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "saved_model.pb"), "w") as f:
        f.write(text)


def test_new_folder_appears_only_when_complete(tmp_path):
    target = tmp_path / "models" / "pwoc3d" / "1"
    with atomic_directory(target) as tmp:
        _write_folder(tmp, "new")
        assert not target.exists()
    assert (target / "saved_model.pb").read_text() == "new"
    assert os.listdir(target.parent) == ["1"]


def test_existing_folder_is_replaced_after_success(tmp_path):
    target = tmp_path / "1"
    _write_folder(target, "old")
    (target / "stale.txt").write_text("from the old export")
    with atomic_directory(target) as tmp:
        _write_folder(tmp, "new")
        assert (target / "saved_model.pb").read_text() == "old"
    assert sorted(os.listdir(target)) == ["saved_model.pb"]
    assert (target / "saved_model.pb").read_text() == "new"
    assert os.listdir(tmp_path) == ["1"]


def test_failure_keeps_the_old_folder_and_removes_the_partial_one(tmp_path):
    target = tmp_path / "1"
    _write_folder(target, "old")
    with pytest.raises(RuntimeError, match="tracing failed"):
        with atomic_directory(target) as tmp:
            _write_folder(tmp, "half")
            raise RuntimeError("tracing failed")
    assert (target / "saved_model.pb").read_text() == "old"
    assert os.listdir(tmp_path) == ["1"]


def test_check_output(tmp_path):
    check_output(str(tmp_path / "absent"), overwrite=False, folder=True)
    existing = tmp_path / "model.onnx"
    existing.write_bytes(b"x")
    with pytest.raises(FileExistsError, match="--overwrite"):
        check_output(str(existing), overwrite=False, folder=False)
    check_output(str(existing), overwrite=True, folder=False)
    with pytest.raises(PWOC3DError, match="is a file"):
        check_output(str(existing), overwrite=True, folder=True)
    with pytest.raises(PWOC3DError, match="is a folder"):
        check_output(str(tmp_path), overwrite=True, folder=False)
