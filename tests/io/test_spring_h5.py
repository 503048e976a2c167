"""Tests of `pwoc3d_keras/io/spring_h5.py` against files laid out as Spring publishes them."""

import sys

import h5py
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError
from pwoc3d_keras.io.spring_h5 import (
    read_spring_disparity,
    read_spring_flow,
    write_spring_disparity,
    write_spring_flow,
)


def _h5(path, key, data):
    with h5py.File(path, "w") as f:
        f.create_dataset(key, data=data, compression="gzip", compression_opts=5)


def test_read_disparity_keeps_nan(tmp_path):
    data = np.array([[1.5, np.nan], [0.0, 7.25]], np.float32)
    path = tmp_path / "a.dsp5"
    _h5(path, "disparity", data)
    disparity = read_spring_disparity(path)
    assert disparity.dtype == np.float32
    np.testing.assert_array_equal(disparity, data)


def test_read_flow(tmp_path):
    data = np.arange(3 * 4 * 2, dtype=np.float32).reshape(3, 4, 2)
    data[1, 2] = np.nan
    path = tmp_path / "a.flo5"
    _h5(path, "flow", data)
    np.testing.assert_array_equal(read_spring_flow(path), data)


def test_write_layout_read_by_h5py(tmp_path):
    flow = np.random.default_rng(0).normal(size=(4, 6, 2))
    disparity = np.full((4, 6), np.nan)
    write_spring_flow(tmp_path / "b.flo5", flow)
    write_spring_disparity(tmp_path / "b.dsp5", disparity)
    with h5py.File(tmp_path / "b.flo5", "r") as f:
        assert list(f.keys()) == ["flow"]
        assert f["flow"].dtype == np.float32 and f["flow"].compression == "gzip"
        np.testing.assert_array_equal(f["flow"][()], flow.astype(np.float32))
    with h5py.File(tmp_path / "b.dsp5", "r") as f:
        assert list(f.keys()) == ["disparity"] and f["disparity"].shape == (4, 6)
        assert np.isnan(f["disparity"][()]).all()


def test_missing_dataset_names_file_and_key(tmp_path):
    path = tmp_path / "wrong.flo5"
    _h5(path, "disparity", np.zeros((2, 2), np.float32))
    with pytest.raises(FormatError, match=r"wrong\.flo5.*'flow'"):
        read_spring_flow(path)


def test_not_hdf5(tmp_path):
    path = tmp_path / "text.dsp5"
    path.write_text("not hdf5")
    with pytest.raises(FormatError, match=r"text\.dsp5.*not an HDF5"):
        read_spring_disparity(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"gone\.dsp5"):
        read_spring_disparity(tmp_path / "gone.dsp5")


def test_stored_shape_checked(tmp_path):
    path = tmp_path / "flat.flo5"
    _h5(path, "flow", np.zeros((2, 2), np.float32))
    with pytest.raises(FormatError, match=r"flat\.flo5.*\(2, 2\)"):
        read_spring_flow(path)


def test_write_rejects_bad_shape_and_leaves_nothing(tmp_path):
    with pytest.raises(FormatError, match=r"\(2, 2, 3\)"):
        write_spring_flow(tmp_path / "c.flo5", np.zeros((2, 2, 3), np.float32))
    with pytest.raises(FormatError, match="int32"):
        write_spring_disparity(tmp_path / "c.dsp5", np.zeros((2, 2), np.int32))
    assert list(tmp_path.iterdir()) == []


def test_missing_h5py_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(ImportError, match=r'pip install "pwoc3d-keras\[spring\]"'):
        read_spring_disparity(tmp_path / "a.dsp5")
