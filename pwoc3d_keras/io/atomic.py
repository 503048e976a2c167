"""Write files so that a crash or an error never leaves a half-written file."""

import contextlib
import os
import pathlib
import tempfile


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    The temporary file lives in the destination folder so that the final
    `os.replace` is a rename on the same file system, which is atomic. On any
    exception the temporary file is removed and `path` is left untouched.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    # Keep compound suffixes (".weights.h5"): writers such as Keras choose
    # the format by the full ending.
    suffix = "".join(pathlib.PurePath(path).suffixes)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode="wb"):
    """Open a temporary file beside `path` for writing; rename it on success."""
    with atomic_path(path) as tmp:
        with open(tmp, mode) as f:
            yield f
