"""The authors' published weights by name: downloaded, checked and converted once.

The authors publish two zips (KITTI fine-tuned, FlyingThings3D pretrained),
each holding TF2 checkpoints (`pwoc3d-kitti.index` + `.data-*`, perhaps also
a `-noocc` checkpoint without the occlusion estimators) in a folder layout
they do not document, and no checksum. So:

- the zip is downloaded (`keras.utils.get_file`) into a fresh temporary
  folder inside the cache (`io.atomic.make_temporary`, swept once its
  process is dead), never onto its final name: Keras writes straight to its
  target and, with no hash to check, would take a file left by a killed
  process for a cached one;
- it must pass `zipfile`'s CRC check, hold `<stem>.index` somewhere, and
  that checkpoint must pass the converter's key check (every key of the
  variant, each of the right shape) — the integrity check we have;
- only then are the Keras weights `<stem>.weights.h5` written (atomically)
  and the zip renamed into the cache, so a later call finds either nothing
  (and retries cleanly) or a checked result, and never touches the network
  again.

The cache is `<Keras home>/models/pwoc3d/`, the Keras home being
`$KERAS_HOME` or `~/.keras`, as for every `keras.utils.get_file` download.
"""

import dataclasses
import os
import pathlib
import shutil
import zipfile

import keras

from pwoc3d_keras.errors import CheckpointError, DownloadError, PWOC3DError
from pwoc3d_keras.io.atomic import atomic_path, make_temporary
from pwoc3d_keras.io.keras_weights import write_weights
from pwoc3d_keras.models.checkpoint import assign_checkpoint, read_checkpoint
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.pwoc3d import PWOC3D

KITTI_URL = "https://cloud.dfki.de/owncloud/index.php/s/DEqe5SQCxSGWRkQ/download"
FT3D_URL = "https://cloud.dfki.de/owncloud/index.php/s/yjFg74FtrLaxZ8j/download"
# For tests only: when set, every zip is fetched from `<this URL>/<zip name>`
# (e.g. http://127.0.0.1:PORT/pwoc3d-kitti.zip) instead of the authors' server.
TEST_BASE_URL_VARIABLE = "PWOC3D_TEST_ONLY_WEIGHTS_BASE_URL"
WEIGHTS_SUFFIX = ".weights.h5"


@dataclasses.dataclass(frozen=True)
class PretrainedWeights:
    """One published checkpoint: `stem`.index inside the zip `archive` served at `url`."""

    name: str
    description: str
    url: str
    archive: str
    stem: str
    variant: str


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
    """Download `entry`'s zip into the folder `work`; DownloadError on any failure."""
    url = download_url(entry)
    try:
        # Keras raises a bare Exception for HTTP and URL errors.
        path = keras.utils.get_file(fname=entry.archive, origin=url,
                                    cache_dir=str(work), cache_subdir=str(work))
    except Exception as error:  # noqa: BLE001 - see above
        raise DownloadError(
            f"cannot download the PWOC-3D {entry.name!r} weights from {url} into "
            f"{cache_folder()}: {error}. {manual_route(entry)}"
        ) from error
    return pathlib.Path(path)


def _convert(entry, archive, work):
    """Check `archive` and build the model of its checkpoint `entry.stem`."""
    downloaded = archive.parent == work
    source = f"the zip downloaded from {download_url(entry)}" if downloaded else str(archive)
    retry = ("Run the command again to download it anew." if downloaded
             else f"Delete or replace {archive}.")
    try:
        with zipfile.ZipFile(archive) as zipped:
            damaged = zipped.testzip()
            names = zipped.namelist()
            if damaged is None:
                zipped.extractall(work / "extracted", members=[
                    name for name in names
                    if pathlib.PurePosixPath(name).name.startswith(entry.stem + ".")])
    except (zipfile.BadZipFile, EOFError) as error:
        raise DownloadError(f"{source} is not a complete zip ({error}); {retry} "
                            f"{manual_route(entry)}") from error
    if damaged is not None:
        raise DownloadError(f"{source} is corrupt (CRC error in {damaged}); {retry} "
                            f"{manual_route(entry)}")
    indexes = sorted((work / "extracted").rglob(entry.stem + ".index"))
    if len(indexes) != 1:
        held = ", ".join(name for name in names if name.endswith(".index")) or "none"
        raise CheckpointError(f"{source} holds {len(indexes)} checkpoints named {entry.stem} "
                              f"(expected one; its checkpoints: {held})")
    prefix = str(indexes[0])[: -len(".index")]
    model = PWOC3D(PWOC3DConfig(variant=entry.variant))
    assign_checkpoint(model, read_checkpoint(prefix), source=f"checkpoint {entry.stem} in {source}")
    return model
