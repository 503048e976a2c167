"""Write Keras `.weights.h5` files so that a failed write is an error, never a crash.

`model.save_weights(path)` has HDF5 write straight to `path`. When the disk
is full, Keras leaves that HDF5 file open; HDF5 retries the failed writes
whenever its objects are freed, fails again, and h5py ends the interpreter
with a segmentation fault. Here HDF5 writes into memory instead, and the
bytes go to the file in one plain write, whose failure is an ordinary
`OSError` (a `StorageError` inside `pwoc3d_keras.io.atomic.atomic_path`).
"""

import io


class _MemoryFile(io.BytesIO):
    """A buffer `save_weights` accepts: Keras checks the ending of `str(filepath)`, h5py writes to the buffer."""

    def __str__(self):
        return "memory.weights.h5"


def write_weights(model, path):
    """Write `model.save_weights`' `.weights.h5` bytes (weights and optimizer state) to `path`."""
    buffer = _MemoryFile()
    model.save_weights(buffer)
    with open(path, "wb") as f:
        f.write(buffer.getbuffer())
