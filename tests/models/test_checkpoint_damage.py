"""A damaged authors' checkpoint is a CheckpointError naming the file, never a reader's traceback."""

import numpy as np
import pytest

from authors_checkpoint import SUFFIX, write_checkpoint
from pwoc3d_keras.errors import CheckpointError
from pwoc3d_keras.models.checkpoint import read_checkpoint

KEY = "pwoc3d/feature_pyramid/conv1a/kernel" + SUFFIX


@pytest.fixture
def checkpoint(tmp_path):
    """A small checkpoint: one 3x3x3x16 kernel, about 2 KB of data."""
    values = np.random.default_rng(0).normal(size=(3, 3, 3, 16)).astype(np.float32)
    return write_checkpoint(str(tmp_path / "pwoc3d"), {KEY: values}), values


def _data_file(prefix):
    return prefix + ".data-00000-of-00001"


def test_the_intact_checkpoint_reads(checkpoint):
    prefix, values = checkpoint
    np.testing.assert_array_equal(read_checkpoint(prefix)[KEY], values)


@pytest.mark.parametrize("damage", ["truncate", "flip_a_byte", "empty"])
def test_a_damaged_data_file_names_the_file_and_the_key(checkpoint, damage):
    prefix, _ = checkpoint
    path = _data_file(prefix)
    with open(path, "rb") as f:
        data = bytearray(f.read())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip_a_byte":
        data[len(data) // 2] ^= 0xFF
    else:
        data = bytearray()
    with open(path, "wb") as f:
        f.write(data)
    with pytest.raises(CheckpointError, match=f"{prefix}.data-00000-of-00001 is truncated or damaged") as error:
        read_checkpoint(prefix)
    assert "conv1a" in str(error.value)


def test_a_garbage_index_names_the_checkpoint(checkpoint):
    prefix, _ = checkpoint
    with open(prefix + ".index", "wb") as f:
        f.write(b"not a checkpoint index" * 10)
    with pytest.raises(CheckpointError, match=f"cannot read TensorFlow checkpoint {prefix}"):
        read_checkpoint(prefix)
