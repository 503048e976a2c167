"""Exceptions that name the file, key, shape or value at fault."""


class PWOC3DError(ValueError):
    """Base class of the package's input errors."""


class FormatError(PWOC3DError):
    """A file is missing, truncated, corrupt or not of the expected format."""


class CheckpointError(PWOC3DError):
    """A checkpoint does not match the network it is loaded into."""


class DownloadError(PWOC3DError):
    """Published weights could not be fetched: no network, an interrupted or corrupt download."""
