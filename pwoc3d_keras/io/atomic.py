"""Write files so that a crash, a kill or a full disk never leaves a half-written file.

Every file or folder is first written under a temporary name beside its
destination, then renamed onto it. Temporaries are named
`TEMPORARY_PREFIX + "<pid>-<random>" + suffix`, so that one left behind by a
killed process is recognised and removed the next time anything is written
into that folder (`remove_stale_temporaries`). They are created with the mode
a plain `open()` or `os.mkdir()` would give (0666 or 0777 less the umask),
and a replaced file keeps its mode, as it would when rewritten in place.

A storage failure (full disk, file too large, no permission, read-only file
system) while writing raises `StorageError` naming the destination, not the
temporary name.
"""

import contextlib
import errno
import os
import pathlib
import secrets
import shutil
import stat

from pwoc3d_keras.errors import PWOC3DError, StorageError

TEMPORARY_PREFIX = ".pwoc3d-tmp-"
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EACCES, errno.EPERM, errno.EROFS})
# Folders this process has already swept: one scan per folder, not per file.
_swept = set()


def _owner_alive(name):
    """Whether the process whose pid a temporary's `name` carries still runs."""
    pid = name[len(TEMPORARY_PREFIX):].split("-", 1)[0]
    if not pid.isdigit():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path):
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)


def remove_stale_temporaries(folder):
    """Delete the temporaries in `folder` whose writing process no longer runs; return their paths."""
    try:
        names = os.listdir(folder)
    except FileNotFoundError:
        return []
    stale = [os.path.join(folder, name) for name in sorted(names)
             if name.startswith(TEMPORARY_PREFIX) and not _owner_alive(name)]
    for path in stale:
        _remove(path)
    return stale


def make_temporary(folder, suffix="", directory=False):
    """Create an empty temporary file (or folder) in `folder`; return its path.

    Stale temporaries of killed processes in `folder` are removed first.
    """
    folder = os.path.abspath(os.fspath(folder))
    with storage_errors(folder):
        os.makedirs(folder, exist_ok=True)
        if folder not in _swept:
            remove_stale_temporaries(folder)
            _swept.add(folder)
        while True:
            path = os.path.join(folder, f"{TEMPORARY_PREFIX}{os.getpid()}-{secrets.token_hex(4)}{suffix}")
            try:
                if directory:
                    os.mkdir(path, 0o777)
                else:
                    os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
                return path
            except FileExistsError:
                continue


def is_storage_error(error):
    """Whether `error` is the storage refusing a write (full, too large, not permitted, read-only)."""
    return isinstance(error, OSError) and error.errno in STORAGE_ERRNOS


@contextlib.contextmanager
def storage_errors(path):
    """Re-raise a storage `OSError` of the body as `StorageError` naming `path`.

    A `StorageError` from within is renamed too: the outermost name is the
    one the user gave, the inner ones are temporaries.
    """
    try:
        yield
    except OSError as error:
        if not is_storage_error(error):
            raise
        raise StorageError(os.fspath(path), error) from error


def _sync(path):
    flags = (os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)) if os.path.isdir(path) else os.O_RDONLY
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def finish_temporary(tmp, path, durable=False):
    """Rename the written temporary `tmp` onto `path` (a file), with the mode a plain write gives.

    `durable` flushes the file and its folder to the disk first, so that the
    rename survives a power cut.
    """
    with storage_errors(path):
        mode = stat.S_IMODE(os.stat(path).st_mode) if os.path.isfile(path) else None
        if mode is not None:
            os.chmod(tmp, mode)
        if durable:
            _sync(tmp)
        os.replace(tmp, path)
        if durable:
            _sync(os.path.dirname(path))


@contextlib.contextmanager
def atomic_path(path, durable=False):
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    The temporary file lives in the destination folder so that the final
    `os.replace` is a rename on the same file system, which is atomic. On any
    exception the temporary file is removed and `path` is left untouched; a
    storage failure is raised as `StorageError` naming `path`. `durable` as
    `finish_temporary`.
    """
    given, path = os.fspath(path), os.path.abspath(os.fspath(path))
    # Keep compound suffixes (".weights.h5"): writers such as Keras choose
    # the format by the full ending.
    suffix = "".join(pathlib.PurePath(path).suffixes)
    tmp = make_temporary(os.path.dirname(path), suffix)
    try:
        with storage_errors(given):
            yield tmp
            finish_temporary(tmp, path, durable)
    except BaseException:
        _remove(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path, mode="wb", durable=False):
    """Open a temporary file beside `path` for writing; rename it on success."""
    with atomic_path(path, durable) as tmp:
        with open(tmp, mode) as f:
            yield f


def atomic_copy(source, path):
    """Put a copy of the file `source` at `path` atomically: a hard link where the file system has them."""
    # Renaming a link onto another link of the same file does nothing and
    # would leave the temporary behind.
    if os.path.exists(path) and os.path.samefile(source, path):
        return
    with atomic_path(path) as tmp:
        os.remove(tmp)
        try:
            os.link(source, tmp)
        except OSError:
            shutil.copyfile(source, tmp)


def check_output_folder(path, what="output folder"):
    """Refuse `path` as a folder to write into when it, or a folder above it, is a file.

    Called before any work, so that a mistyped output fails at once rather
    than after the model ran. Raises PWOC3DError naming `what`, `path` and the
    file in the way.
    """
    path = os.path.abspath(os.fspath(path))
    probe = path
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        where = "" if probe == path else f": {probe} is a file"
        raise PWOC3DError(f"{what} {path} is not a folder{where}")
