"""A bounded download of a published zip, and the checks of its members before anything is extracted.

The published weights come from a server this package does not control, so
nothing it sends is trusted: the transfer stops at a size limit whatever the
server announces, and a zip is read only once every member has a relative
path inside the archive, is no symbolic link, and the checkpoint's files
declare no more than the limit; then only those files are extracted, each
copy again bounded by what it declared.
"""

import http.client
import pathlib
import shutil
import stat
import urllib.error
import urllib.request

import keras

from pwoc3d_keras.errors import DownloadError
from pwoc3d_keras.io.atomic import is_storage_error

_CHUNK = 1 << 20
_TIMEOUT_SECONDS = 60


def download(url, path, limit):
    """Stream `url` into the file `path`, at most `limit` bytes, with a progress bar.

    Raises DownloadError saying why (the caller names the URL) for a server
    that cannot be reached or answers with an error, a length announced above
    `limit`, a body that grows past it (announced or not), and one that ends
    before its announced length. A disk that refuses the bytes raises its
    StorageError unchanged.
    """
    request = urllib.request.Request(url, headers={"User-Agent": "pwoc3d-keras"})
    try:
        with urllib.request.urlopen(request, timeout=_TIMEOUT_SECONDS) as response, open(path, "wb") as f:
            announced = response.headers.get("Content-Length")
            announced = int(announced) if announced is not None and announced.isdigit() else None
            if announced is not None and announced > limit:
                raise DownloadError(f"the server announces {announced:,} bytes, more than the {limit:,} that "
                                    f"these weights can take; refused, nothing kept")
            progress = keras.utils.Progbar(announced, unit_name="byte")
            received = 0
            while chunk := response.read(_CHUNK):
                received += len(chunk)
                if received > limit:
                    raise DownloadError(f"the server sent more than {limit:,} bytes, more than these weights can "
                                        f"take; refused, nothing kept")
                f.write(chunk)
                progress.update(received)
    except DownloadError:
        raise
    except OSError as error:
        if is_storage_error(error) and not isinstance(error, urllib.error.URLError):
            raise
        raise DownloadError(str(error)) from error
    except (http.client.HTTPException, ValueError) as error:
        raise DownloadError(f"{type(error).__name__}: {error}") from error
    if announced is not None and received != announced:
        raise DownloadError(f"the transfer is incomplete: {received:,} of {announced:,} bytes")


def checked_members(zipped, names, limit, source):
    """The members of the open ZipFile `zipped` whose file names are in `names`, once all members pass.

    Every member must have a relative path without "..", and none may be a
    symbolic link; the chosen ones together may declare at most `limit`
    bytes. Raises DownloadError naming `source` and the member at fault.
    """
    for info in zipped.infolist():
        path = pathlib.PurePosixPath(info.filename.replace("\\", "/"))
        if path.is_absolute() or ".." in path.parts or (path.parts and path.parts[0].endswith(":")):
            raise DownloadError(f"{source} holds the member {info.filename!r}, whose path leaves the archive; "
                                f"refused, nothing extracted")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise DownloadError(f"{source} holds the member {info.filename!r}, a symbolic link; refused, "
                                f"nothing extracted")
    chosen = [info for info in zipped.infolist() if pathlib.PurePosixPath(info.filename).name in names]
    declared = sum(info.file_size for info in chosen)
    if declared > limit:
        largest = max(chosen, key=lambda info: info.file_size)
        raise DownloadError(f"{source}: its checkpoint's members declare {declared:,} bytes ({largest.filename!r} "
                            f"{largest.file_size:,}), more than the {limit:,} its weights can take; refused, "
                            f"nothing extracted")
    return chosen


def extract(zipped, info, folder):
    """Extract the member `info` as `folder / its file name`, reading no more than it declared.

    The zip reader checks the member's CRC at its end (BadZipFile on a
    mismatch); the bound stops a member whose data inflates past its
    declared size. Returns the path written.
    """
    target = pathlib.Path(folder) / pathlib.PurePosixPath(info.filename).name
    with zipped.open(info) as source, open(target, "wb") as f:
        shutil.copyfileobj(_Bounded(source, info), f, _CHUNK)
    return target


class _Bounded:
    """A reader of a zip member that refuses to give more than the member declared."""

    def __init__(self, source, info):
        self._source, self._info, self._read = source, info, 0

    def read(self, size=-1):
        data = self._source.read(size)
        self._read += len(data)
        if self._read > self._info.file_size:
            raise DownloadError(f"the member {self._info.filename!r} inflates past the {self._info.file_size:,} "
                                f"bytes it declares; refused")
        return data
