"""write_weights: the bytes of `save_weights`, and a full disk is an error, not a segfault."""

import os
import subprocess
import sys
import textwrap

import keras
import numpy as np
import pytest

from pwoc3d_keras.io.keras_weights import write_weights


def _model():
    model = keras.Sequential([keras.Input((4,)), keras.layers.Dense(3), keras.layers.Dense(2)])
    model.compile(keras.optimizers.Adam(), "mse")
    model.fit(np.ones((2, 4)), np.zeros((2, 2)), verbose=0)
    return model


@pytest.mark.multibackend
def test_the_file_loads_as_keras_wrote_it(tmp_path):
    model = _model()
    write_weights(model, tmp_path / "ours.weights.h5")
    model.save_weights(tmp_path / "keras.weights.h5")
    for name in ("ours", "keras"):
        loaded = _model()
        loaded.load_weights(tmp_path / f"{name}.weights.h5")
        for a, b in zip(loaded.weights + loaded.optimizer.variables, model.weights + model.optimizer.variables):
            np.testing.assert_array_equal(keras.ops.convert_to_numpy(a), keras.ops.convert_to_numpy(b))


@pytest.mark.large
def test_a_full_disk_neither_crashes_nor_leaves_a_file(full_disk):
    """`save_weights` onto a full disk ended the process with a segmentation fault (issue 11)."""
    folder, preexec_fn = full_disk
    code = textwrap.dedent(f"""
        import sys
        import keras
        from pwoc3d_keras.errors import StorageError
        from pwoc3d_keras.io.atomic import atomic_path
        from pwoc3d_keras.io.keras_weights import write_weights
        model = keras.Sequential([keras.Input((256,))] + [keras.layers.Dense(256) for _ in range(8)])
        try:
            with atomic_path({str(folder / "model.weights.h5")!r}) as tmp:
                write_weights(model, tmp)
        except StorageError as error:
            print(error)
            sys.exit(3)
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, preexec_fn=preexec_fn,
                            timeout=300)
    assert result.returncode == 3, result.stderr[-3000:]
    assert result.stdout.startswith(f"cannot write {folder / 'model.weights.h5'}: ")
    assert os.listdir(folder) == []
