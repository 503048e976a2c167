"""Exceptions that name the file, key, shape or value at fault."""

import os


class PWOC3DError(ValueError):
    """Base class of the package's input errors."""


class FormatError(PWOC3DError):
    """A file is missing, truncated, corrupt or not of the expected format."""


class CheckpointError(PWOC3DError):
    """A checkpoint does not match the network it is loaded into."""


class StorageError(OSError):
    """Writing a file failed because of the storage: full, file too large, no permission, read-only.

    `path` is the file the user asked for (not a temporary name); `errno` that of the failure.
    """

    def __init__(self, path, error):
        super().__init__(error.errno, os.strerror(error.errno), os.fspath(path))
        self.path = os.fspath(path)

    def __str__(self):
        return f"cannot write {self.path}: {self.strerror}"


class DownloadError(PWOC3DError):
    """Published weights could not be fetched: no network, an interrupted or corrupt download."""
