"""The authors' published weights by name: downloaded, checked and converted once.

The authors publish two zips (KITTI fine-tuned, FlyingThings3D pretrained),
each holding TF2 checkpoints (`pwoc3d-kitti.index` + `.data-*`, perhaps also
a `-noocc` checkpoint without the occlusion estimators) in a folder layout
they do not document, and no checksum. So:

- the zip is downloaded (`download.download`, at most `max_bytes` of the
  entry, whatever the server announces) into a fresh temporary folder
  inside the cache (`io.atomic.make_temporary`, swept once its process is
  dead), never onto its final name, so that a file left by a killed process
  is never taken for a cached one;
- every member must have a path inside the archive and be no symbolic link,
  the checkpoint's two files `<stem>.index` and `<stem>.data-*` must declare
  no more than `max_bytes` (`download.checked_members`); only those two are
  extracted, each bounded and CRC-checked, and the checkpoint must pass the
  converter's key check (every key of the variant, each of the right
  shape) — the integrity check we have;
- only then are the Keras weights `<stem>.weights.h5` written (atomically)
  and the zip renamed into the cache, so a later call finds either nothing
  (and retries cleanly) or a checked result, and never touches the network
  again.

The cache is `<Keras home>/models/pwoc3d/`, the Keras home being
`$KERAS_HOME` or `~/.keras`, as for Keras' own downloads.
"""

import dataclasses
import os
import pathlib
import shutil
import zipfile

from pwoc3d_keras.errors import CheckpointError, DownloadError, PWOC3DError
from pwoc3d_keras.io.atomic import atomic_path, make_temporary
from pwoc3d_keras.io.keras_weights import write_weights
from pwoc3d_keras.models.checkpoint import CHECKPOINT_DATA_SUFFIX, assign_checkpoint, read_checkpoint
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.convolutions import placeholder_kernels
from pwoc3d_keras.models.download import checked_members, download, extract
from pwoc3d_keras.models.pwoc3d import PWOC3D

KITTI_URL = "https://cloud.dfki.de/owncloud/index.php/s/DEqe5SQCxSGWRkQ/download"
FT3D_URL = "https://cloud.dfki.de/owncloud/index.php/s/yjFg74FtrLaxZ8j/download"
# For tests only: when set, every zip is fetched from `<this URL>/<zip name>`
# (e.g. http://127.0.0.1:PORT/pwoc3d-kitti.zip) instead of the authors' server.
TEST_BASE_URL_VARIABLE = "PWOC3D_TEST_ONLY_WEIGHTS_BASE_URL"
WEIGHTS_SUFFIX = ".weights.h5"
# The most a published zip, and the checkpoint extracted from it, may take.
# The full network's float32 weights are 32 MB, 97 MB with Adam's two moments;
# a zip with both variants and their moments about 170 MB. The authors do not
# publish their zips' sizes; this leaves a margin of three over that.
MAX_ZIP_BYTES = 512 * 2**20


@dataclasses.dataclass(frozen=True)
class PretrainedWeights:
    """One published checkpoint: `stem`.index inside the zip `archive` served at `url`.

    `max_bytes` bounds the download and the checkpoint extracted from it.
    """

    name: str
    description: str
    url: str
    archive: str
    stem: str
    variant: str
    max_bytes: int = MAX_ZIP_BYTES


PRETRAINED = {
    entry.name: entry
    for entry in (
        PretrainedWeights("kitti", "KITTI 2015 fine-tuned, with occlusion estimation",
                          KITTI_URL, "pwoc3d-kitti.zip", "pwoc3d-kitti", "full"),
        PretrainedWeights("kitti-noocc", "KITTI 2015 fine-tuned, without occlusion "
                          "(if the KITTI zip holds it)",
                          KITTI_URL, "pwoc3d-kitti.zip", "pwoc3d-kitti-noocc", "fpn"),
        PretrainedWeights("ft3d", "FlyingThings3D pretrained, with occlusion estimation",
                          FT3D_URL, "pwoc3d-ft3d.zip", "pwoc3d-ft3d", "full"),
        PretrainedWeights("ft3d-noocc", "FlyingThings3D pretrained, without occlusion "
                          "(if the FlyingThings3D zip holds it)",
                          FT3D_URL, "pwoc3d-ft3d.zip", "pwoc3d-ft3d-noocc", "fpn"),
    )
}


def is_pretrained_name(path):
    """True if `path` names published weights and is not an existing file or folder."""
    return os.fspath(path) in PRETRAINED and not os.path.exists(path)


def cache_folder():
    """`<Keras home>/models/pwoc3d`, read from `KERAS_HOME` at each call."""
    home = os.environ.get("KERAS_HOME") or os.path.join(os.path.expanduser("~"), ".keras")
    return pathlib.Path(home) / "models" / "pwoc3d"


def weights_entry(name):
    """The table entry `name`; PWOC3DError listing the names for an unknown one."""
    if name not in PRETRAINED:
        raise PWOC3DError(f"no published PWOC-3D weights named {name!r}; "
                          f"the names are {', '.join(PRETRAINED)}")
    return PRETRAINED[name]


def download_url(entry):
    """The URL of `entry`'s zip (the test-only base URL, when set, replaces the authors')."""
    base = os.environ.get(TEST_BASE_URL_VARIABLE)
    return f"{base.rstrip('/')}/{entry.archive}" if base else entry.url


def cached_weights_path(name):
    """Where the converted weights of `name` are cached (whether or not they exist)."""
    return cache_folder() / (weights_entry(name).stem + WEIGHTS_SUFFIX)


def pretrained_config(name):
    """The PWOC3DConfig of the published weights `name`."""
    return PWOC3DConfig(variant=weights_entry(name).variant)


def manual_route(entry):
    """How to install `entry` without this module's download."""
    folder = cache_folder()
    return (
        f"Without network access: download {download_url(entry)} by hand and either put the "
        f"zip in {folder} as {entry.archive} (it is checked and converted on the next call), "
        f"or unzip it and run `pwoc3d convert UNZIPPED/.../{entry.stem} "
        f"-o {folder / (entry.stem + WEIGHTS_SUFFIX)}`."
    )


def pretrained_weights(name):
    """The path of the converted Keras weights of `name`, fetched and converted if not cached.

    Raises DownloadError (no network, an interrupted or corrupt download)
    naming the URL, the cache folder and the manual route, and
    CheckpointError if the zip holds no matching checkpoint.
    """
    entry = weights_entry(name)
    target = cached_weights_path(name)
    if target.is_file():
        return target
    folder = cache_folder()
    work = pathlib.Path(make_temporary(folder, directory=True))
    try:
        cached_zip = folder / entry.archive
        archive = cached_zip if cached_zip.is_file() else _download(entry, work)
        model = _convert(entry, archive, work)
        with atomic_path(target) as tmp:
            write_weights(model, tmp)
        if archive != cached_zip:
            os.replace(archive, cached_zip)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target


def _download(entry, work):
    """Download `entry`'s zip into the folder `work` (at most `entry.max_bytes`); DownloadError on any failure."""
    url = download_url(entry)
    path = work / entry.archive
    try:
        download(url, path, entry.max_bytes)
    except DownloadError as error:
        raise DownloadError(
            f"cannot download the PWOC-3D {entry.name!r} weights from {url} into {cache_folder()}: {error}. "
            f"{manual_route(entry)}"
        ) from error
    return path


def _convert(entry, archive, work):
    """Check `archive` and build the model of its checkpoint `entry.stem`."""
    downloaded = archive.parent == work
    source = f"the zip downloaded from {download_url(entry)}" if downloaded else str(archive)
    retry = ("Run the command again to download it anew." if downloaded
             else f"Delete or replace {archive}.")
    files = (entry.stem + ".index", entry.stem + CHECKPOINT_DATA_SUFFIX)
    extracted = work / "extracted"
    extracted.mkdir()
    try:
        with zipfile.ZipFile(archive) as zipped:
            names = zipped.namelist()
            members = checked_members(zipped, files, entry.max_bytes, source)
            found = sorted(pathlib.PurePosixPath(info.filename).name for info in members)
            if found != sorted(files):
                held = ", ".join(name for name in names if name.endswith(".index")) or "none"
                raise CheckpointError(f"{source} holds {found.count(files[0])} checkpoints named {entry.stem} "
                                      f"with their data (expected one; its checkpoints: {held})")
            for info in members:
                extract(zipped, info, extracted)
    except (zipfile.BadZipFile, EOFError) as error:
        # BadZipFile also on a member whose CRC does not match its data.
        raise DownloadError(f"{source} is not a complete zip, or it is corrupt ({error}); {retry} "
                            f"{manual_route(entry)}") from error
    except DownloadError as error:
        raise DownloadError(f"{error}. {retry} {manual_route(entry)}") from error
    prefix = str(extracted / entry.stem)
    with placeholder_kernels():
        model = PWOC3D(PWOC3DConfig(variant=entry.variant))
    assign_checkpoint(model, read_checkpoint(prefix), source=f"checkpoint {entry.stem} in {source}")
    return model
