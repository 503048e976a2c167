"""One writer per folder: an exclusive `flock` on the folder itself.

`pwoc3d train` holds its run folder and `pwoc3d predict` / `pwoc3d export`
their output folder for as long as they write there, so that a second
process aimed at the same folder stops at once instead of replacing the
first one's files. The lock is taken on the folder's own descriptor, so it
leaves no file behind, and the kernel drops it when its process ends, so a
killed process never leaves the folder locked.
"""

import contextlib
import fcntl
import os

from pwoc3d_keras.errors import PWOC3DError

_PROC_LOCKS = "/proc/locks"


def _holder(folder_stat):
    """The PID holding a `flock` on the folder of `folder_stat`, from Linux's /proc/locks; None elsewhere.

    A line reads `1: FLOCK  ADVISORY  WRITE 4242 fd:01:1234567 0 EOF`: the
    PID, then the device as hexadecimal major:minor and the inode.
    """
    device = f"{os.major(folder_stat.st_dev):02x}:{os.minor(folder_stat.st_dev):02x}:{folder_stat.st_ino}"
    try:
        with open(_PROC_LOCKS) as f:
            for line in f:
                fields = line.split()
                if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == device:
                    return int(fields[4])
    except (OSError, ValueError):
        return None
    return None


@contextlib.contextmanager
def folder_lock(folder, command):
    """Hold an exclusive lock on `folder` (created if missing) while the block runs.

    Raises PWOC3DError naming the folder, the holder's PID (where the system
    tells it) and the ways on, if another process holds it; `command` names
    what this process is (e.g. "pwoc3d train").
    """
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    descriptor = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(os.fstat(descriptor))
            holder = f"process {pid}" if pid is not None else "another process"
            raise PWOC3DError(
                f"{folder} is in use: {holder} is writing there; wait for it to end, or give {command} "
                f"another output folder"
            ) from None
        yield
    finally:
        # Closing the descriptor releases the lock.
        os.close(descriptor)
