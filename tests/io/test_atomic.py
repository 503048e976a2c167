"""Atomic writes: modes as a plain open gives, temporaries a kill leaves are swept, a full disk is named."""

import errno
import os
import signal
import stat
import subprocess
import sys
import textwrap

import pytest

from pwoc3d_keras.errors import PWOC3DError, StorageError
from pwoc3d_keras.io.atomic import (
    TEMPORARY_PREFIX,
    atomic_open,
    atomic_path,
    check_output_folder,
    make_temporary,
    remove_stale_temporaries,
)


def _child(code, preexec_fn=None):
    """Run `code` in a fresh Python process; its CompletedProcess (text output)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          preexec_fn=preexec_fn, timeout=300)


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask():
    """Set the process's umask for a test; the previous one is restored."""
    previous = os.umask(0o022)
    yield os.umask
    os.umask(previous)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002])
def test_files_and_folders_get_the_mode_of_a_plain_open(tmp_path, umask, mask):
    umask(mask)
    with open(tmp_path / "plain", "wb"):
        pass
    os.mkdir(tmp_path / "plain_folder")
    with atomic_open(tmp_path / "result.sfl") as f:
        f.write(b"data")
    with atomic_path(tmp_path / "weights.weights.h5") as tmp:
        with open(tmp, "wb") as f:
            f.write(b"data")
    folder = make_temporary(tmp_path, directory=True)
    assert _mode(tmp_path / "result.sfl") == _mode(tmp_path / "weights.weights.h5") == _mode(tmp_path / "plain")
    assert _mode(tmp_path / "plain") == 0o666 & ~mask
    assert _mode(folder) == _mode(tmp_path / "plain_folder") == 0o777 & ~mask


def test_a_replaced_file_keeps_its_mode(tmp_path):
    path = tmp_path / "best.weights.h5"
    path.write_bytes(b"old")
    os.chmod(path, 0o640)
    with atomic_open(path) as f:
        f.write(b"new")
    assert path.read_bytes() == b"new"
    assert _mode(path) == 0o640


@pytest.mark.large
def test_a_killed_writer_leaves_a_temporary_that_the_next_write_removes(tmp_path):
    result = _child(f"""
        import os, signal
        from pwoc3d_keras.io.atomic import atomic_open
        with atomic_open({str(tmp_path / "result.sfl")!r}) as f:
            f.write(b"half of it")
            f.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    assert result.returncode == -signal.SIGKILL, result.stderr
    left = os.listdir(tmp_path)
    assert len(left) == 1 and left[0].startswith(TEMPORARY_PREFIX), left
    with atomic_open(tmp_path / "other.sfl") as f:
        f.write(b"x")
    assert os.listdir(tmp_path) == ["other.sfl"]


@pytest.mark.large
def test_temporaries_of_running_processes_are_kept(tmp_path):
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        alive = tmp_path / f"{TEMPORARY_PREFIX}{sleeper.pid}-0000.onnx"
        alive.write_bytes(b"")
        dead = tmp_path / f"{TEMPORARY_PREFIX}{sleeper.pid}-0001"
        dead.mkdir()
        assert remove_stale_temporaries(tmp_path) == []
        sleeper.kill()
        sleeper.wait()
        assert remove_stale_temporaries(tmp_path) == [str(alive), str(dead)]
        assert os.listdir(tmp_path) == []
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.large
def test_a_full_disk_is_named_and_leaves_nothing(full_disk):
    folder, preexec_fn = full_disk
    result = _child(f"""
        import sys
        from pwoc3d_keras.errors import StorageError
        from pwoc3d_keras.io.atomic import atomic_open
        try:
            with atomic_open({str(folder / "big.sfl")!r}) as f:
                f.write(bytes(4 << 20))
        except StorageError as error:
            print(error, error.errno)
            sys.exit(3)
    """, preexec_fn)
    assert result.returncode == 3, result.stderr
    assert result.stdout.split()[:3] == ["cannot", "write", f"{folder / 'big.sfl'}:"]
    assert int(result.stdout.split()[-1]) in (errno.ENOSPC, errno.EFBIG)
    assert os.listdir(folder) == []


def test_check_output_folder(tmp_path):
    check_output_folder(tmp_path / "new" / "deeper", "-o")
    file = tmp_path / "results.txt"
    file.write_text("x")
    with pytest.raises(PWOC3DError, match=f"-o {file} is not a folder"):
        check_output_folder(file, "-o")
    with pytest.raises(PWOC3DError, match=f"{file} is a file"):
        check_output_folder(file / "sub", "-o")


def test_storage_error_names_the_destination():
    error = StorageError("runs/a/best.weights.h5", OSError(errno.ENOSPC, "Can't write data (h5py's words)"))
    assert str(error) == "cannot write runs/a/best.weights.h5: No space left on device"
    assert isinstance(error, OSError) and error.errno == errno.ENOSPC
