"""One writer per folder: a second holder is refused naming the first one's PID; an ended holder leaves no lock."""

import os
import subprocess
import sys
import textwrap

import pytest

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.io.folder_lock import folder_lock

_HOLDER = textwrap.dedent("""
    import sys, time
    from pwoc3d_keras.io.folder_lock import folder_lock

    with folder_lock(sys.argv[1], "the test"):
        print("locked", flush=True)
        time.sleep(60)
""")


@pytest.fixture
def holder(tmp_path):
    """A child process holding `tmp_path / "run"`; killed at the end."""
    folder = tmp_path / "run"
    child = subprocess.Popen([sys.executable, "-c", _HOLDER, str(folder)], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline() == "locked\n"
    yield folder, child
    child.kill()
    child.wait()


def test_a_second_writer_is_refused_naming_the_holder(holder):
    folder, child = holder
    with pytest.raises(PWOC3DError, match=f"{folder} is in use: process {child.pid} is writing there"):
        with folder_lock(folder, "pwoc3d train"):
            pass


def test_a_killed_holder_leaves_the_folder_free_and_no_file(holder):
    folder, child = holder
    child.kill()
    child.wait()
    with folder_lock(folder, "pwoc3d train"):
        assert os.listdir(folder) == []


def test_the_lock_is_released_after_the_block_and_held_inside_it(tmp_path):
    with folder_lock(tmp_path / "out", "pwoc3d predict"):
        with pytest.raises(PWOC3DError, match="is in use"):
            with folder_lock(tmp_path / "out", "pwoc3d predict"):
                pass
    with folder_lock(tmp_path / "out", "pwoc3d predict"):
        pass
