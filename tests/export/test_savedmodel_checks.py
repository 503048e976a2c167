"""The exported SavedModel refuses what PWOC-3D does not take, called from TensorFlow alone, naming what is wrong."""

import json
import subprocess
import sys
import textwrap

import pytest

from pwoc3d_keras.export import export_pwoc3d
from small_networks import small_model

pytestmark = pytest.mark.large

# (batch, height, width, channels) of left_t0, right_t0, left_t1, right_t1; or a rank of its own.
GOOD = (1, 64, 64, 3)
CASES = {
    "sizes differ": ([GOOD, (1, 128, 64, 3), GOOD, GOOD],
                     "the four images must have the same batch, height and width; right_t0 differs from left_t0"),
    "batches differ": ([GOOD, GOOD, (2, 64, 64, 3), GOOD],
                       "the four images must have the same batch, height and width; left_t1 differs from left_t0"),
    "rank 3": ([(64, 64, 3)] * 4, "is not compatible with expected shape [?,?,?,3]"),
    "rank 5": ([(1, 1, 64, 64, 3)] * 4, "is not compatible with expected shape [?,?,?,3]"),
    "4 channels": ([(1, 64, 64, 4)] * 4, "is not compatible with expected shape [?,?,?,3]"),
    "batch 0": ([(0, 64, 64, 3)] * 4, "the batch is empty: give at least one sample"),
    "1x1 images": ([(1, 1, 1, 3)] * 4, "height and width must be at least 64 pixels"),
    "63 rows": ([(1, 63, 64, 3)] * 4, "height and width must be at least 64 pixels"),
    "good": ([GOOD] * 4, None),
}

# A fresh interpreter with TensorFlow only: what a server has.
_CALL = textwrap.dedent("""
    import json, sys
    import numpy as np
    import tensorflow as tf

    keys = ["left_t0", "right_t0", "left_t1", "right_t1"]
    serve = tf.saved_model.load(sys.argv[1]).signatures["serving_default"]
    results = {}
    for name, shapes in json.loads(sys.argv[2]).items():
        images = {key: tf.zeros(shape, tf.float32) for key, shape in zip(keys, shapes)}
        try:
            outputs = serve(**images)
            results[name] = {"ok": {key: value.shape.as_list() for key, value in outputs.items()}}
        except tf.errors.InvalidArgumentError as error:
            results[name] = {"error": error.message}
    print(json.dumps(results))
""")


@pytest.fixture(scope="module")
def called(tmp_path_factory):
    folder = tmp_path_factory.mktemp("checks") / "pwoc3d"
    export_pwoc3d(small_model("full"), folder, format="saved_model", verbose=False)
    shapes = {name: case[0] for name, case in CASES.items()}
    result = subprocess.run([sys.executable, "-c", _CALL, str(folder), json.dumps(shapes)], capture_output=True,
                            text=True, env={"TF_CPP_MIN_LOG_LEVEL": "3", "PATH": "/usr/bin:/bin"}, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_call_is_refused_naming_why_or_served(called, name):
    _, message = CASES[name]
    if message is None:
        assert called[name] == {"ok": {"scene_flow": [1, 64, 64, 4], "occlusion": [1, 16, 16, 3]}}
    else:
        assert message in called[name].get("error", ""), called[name]
