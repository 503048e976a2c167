"""A run's backup: one generation per finished epoch, which no kill, power cut or full disk can damage.

Layout of a backup folder:

    epoch-NNNN.state.weights.h5   model and optimizer after epoch NNNN (counted from 1)
    epoch-NNNN.best.weights.h5    the network's weights, when epoch NNNN set a new best
    epoch-NNNN.json               the commit record: the files above with their SHA-256,
                                  and what the callback keeps (training log, best epoch)

A generation's files are each written to a temporary name, flushed to the disk
and renamed (`pwoc3d_keras.io.atomic`); its JSON record is written the same way
last, so the generation exists exactly when all of it is on the disk. A kill
at any moment leaves the previous generation whole. The newest two are kept
(and every file a kept record names), so that one found damaged later (a bad
sector, a truncation by hand) falls back to the one before; the checksums find
damage that an HDF5 reader would load as garbage weights.

Runs written before this layout hold Keras' `BackupAndRestore` files
(`latest.weights.h5`, `training_metadata.json`); they are read as a generation
without checksums.
"""

import dataclasses
import hashlib
import json
import os
import re

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.atomic import atomic_open, atomic_path

_RECORD = re.compile(r"epoch-(\d{4,})\.json$")
_FILE = re.compile(r"epoch-(\d{4,})\.")
KERAS_WEIGHTS, KERAS_METADATA = "latest.weights.h5", "training_metadata.json"
KEPT_GENERATIONS = 2


@dataclasses.dataclass
class Generation:
    """One committed epoch: `files` maps a role ("state", "best") to a file name in `folder`."""

    folder: str
    epoch: int
    files: dict
    record: dict

    def path(self, role):
        """The path of the file of `role`, or None if this generation has none."""
        name = self.files.get(role)
        return None if name is None else os.path.join(self.folder, name)


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_name(epoch, role):
    """`epoch-NNNN.ROLE.weights.h5`: the file of `role` in generation `epoch`."""
    return f"epoch-{epoch:04d}.{role}.weights.h5"


def commit_generation(folder, epoch, writers, record):
    """Write generation `epoch`: `writers` maps a role to `write(path)`, `record` is kept with it.

    `record` may name files of earlier generations under "files" (e.g. a
    best that did not change); they are kept as long as this generation is.
    Returns the committed `Generation`; older ones beyond `KEPT_GENERATIONS`
    are deleted after the commit. Raises `StorageError` (nothing committed)
    when the disk refuses a write.
    """
    files, checksums = dict(record.get("files", {})), dict(record.get("sha256", {}))
    for role, write in writers.items():
        name = file_name(epoch, role)
        with atomic_path(os.path.join(folder, name), durable=True) as tmp:
            write(tmp)
            checksums[name] = _sha256(tmp)
        files[role] = name
    record = {**record, "epoch": epoch, "files": files, "sha256": checksums}
    with atomic_open(os.path.join(folder, f"epoch-{epoch:04d}.json"), "w", durable=True) as f:
        json.dump(record, f, indent=1)
    generation = Generation(folder, epoch, files, record)
    _prune(folder, epoch)
    return generation


def _records(folder):
    try:
        names = os.listdir(folder)
    except FileNotFoundError:
        return []
    return sorted(((int(m.group(1)), name) for name in names if (m := _RECORD.match(name))), reverse=True)


def _prune(folder, newest):
    """Delete the generations older than the `KEPT_GENERATIONS` newest, and Keras' own files."""
    records = _records(folder)
    kept = [epoch for epoch, _ in records if epoch <= newest][:KEPT_GENERATIONS]
    referenced = set()
    for epoch in kept:
        with open(os.path.join(folder, f"epoch-{epoch:04d}.json")) as f:
            referenced.update(json.load(f)["files"].values())
    # Records first: a generation whose files are half gone must not look committed.
    for epoch, name in records:
        if epoch < min(kept):
            os.remove(os.path.join(folder, name))
    for name in os.listdir(folder):
        match = _FILE.match(name)
        stale = match and int(match.group(1)) < min(kept) and name not in referenced
        if stale or name in (KERAS_WEIGHTS, KERAS_METADATA, KERAS_WEIGHTS + ".bkp", KERAS_METADATA + ".bkp"):
            os.remove(os.path.join(folder, name))


def _verified(folder, epoch, name):
    """The `Generation` of record `name`; FormatError naming the damaged or missing file."""
    path = os.path.join(folder, name)
    try:
        with open(path) as f:
            record = json.load(f)
        files, checksums = record["files"], record["sha256"]
    except (ValueError, KeyError, TypeError) as error:
        raise FormatError(f"{path} is damaged ({error})") from error
    for name in files.values():
        file = os.path.join(folder, name)
        if not os.path.isfile(file):
            raise FormatError(f"{file} is missing")
        if _sha256(file) != checksums.get(name):
            raise FormatError(f"{file} is damaged: its SHA-256 differs from the one recorded when it was "
                              f"written ({os.path.getsize(file)} bytes now)")
    return Generation(folder, epoch, files, record)


def _keras_generation(folder):
    """Keras' `BackupAndRestore` files as an unverified generation, or None."""
    metadata = os.path.join(folder, KERAS_METADATA)
    if not os.path.isfile(metadata):
        return None
    try:
        with open(metadata) as f:
            epoch = int(json.load(f)["epoch"])
    except (ValueError, KeyError, TypeError) as error:
        raise FormatError(f"{metadata} is damaged ({error})") from error
    return Generation(folder, epoch, {"state": KERAS_WEIGHTS}, {"epoch": epoch})


def committed_generations(folder):
    """The committed generations in `folder`, newest first, each checked against its checksums.

    Yields a `Generation`, or the `FormatError` of one found damaged (the
    caller reports it and tries the next).
    """
    records = _records(folder)
    if not records:
        keras_generation = _keras_generation(folder)
        if keras_generation is not None:
            yield keras_generation
        return
    for epoch, name in records:
        try:
            yield _verified(folder, epoch, name)
        except FormatError as error:
            yield error
