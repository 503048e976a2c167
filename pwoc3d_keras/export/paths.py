"""Write an export (a file or a SavedModel folder) without ever leaving half of one.

`pwoc3d_keras.io.atomic.atomic_path` covers single files; a SavedModel is a
folder, which `os.replace` cannot put over an existing non-empty folder, so
the old output is moved aside first and deleted only once the new one is in
place.
"""

import contextlib
import os
import shutil

from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.io.atomic import make_temporary, storage_errors


def check_output(path, overwrite, folder):
    """Refuse an output that exists (unless `overwrite`) or is of the wrong kind.

    `folder` says whether the export is a folder (SavedModel) or a file.
    Raises FileExistsError or PWOC3DError naming `path`.
    """
    if not os.path.lexists(path):
        return
    if not overwrite:
        raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
    if folder and not os.path.isdir(path):
        raise PWOC3DError(f"{path} is a file; a SavedModel is written as a folder")
    if not folder and os.path.isdir(path):
        raise PWOC3DError(f"{path} is a folder; this format is written as a single file")


def _remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.remove(path)


@contextlib.contextmanager
def atomic_directory(path):
    """Yield an empty temporary folder beside `path`; put it at `path` on success.

    The folder is one of `pwoc3d_keras.io.atomic`'s temporaries (removed by a
    later write there if this process is killed), with the mode `os.mkdir`
    gives. On an exception the temporary folder is deleted and `path` is untouched.
    An existing `path` is replaced only after the body succeeded; it is
    renamed aside and restored if the final rename fails.
    """
    given, path = os.fspath(path), os.path.abspath(os.fspath(path))
    parent = os.path.dirname(path)
    tmp = make_temporary(parent, directory=True)
    try:
        with storage_errors(given):
            yield tmp
    except BaseException:
        _remove(tmp)
        raise
    backup = None
    if os.path.lexists(path):
        backup = make_temporary(parent, ".old", directory=True)
        os.rmdir(backup)
        os.replace(path, backup)
    try:
        os.replace(tmp, path)
    except BaseException:
        if backup is not None:
            os.replace(backup, path)
        _remove(tmp)
        raise
    if backup is not None:
        _remove(backup)
