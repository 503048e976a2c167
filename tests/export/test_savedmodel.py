"""SavedModel export: loaded by TensorFlow alone, it reproduces the Keras model.

Marked multibackend: under JAX and PyTorch the export goes through the child
TensorFlow process, and the Keras outputs it is compared with come from
that backend.
"""

import json
import subprocess
import sys
import textwrap

import keras
import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.export import export_pwoc3d
from export_checks import assert_close, random_images

pytestmark = [pytest.mark.multibackend, pytest.mark.large]

# Three sizes and two batch sizes; 64x128 is already a multiple of 64, 128x192 too
# but with a different aspect, so the graph cannot have kept one size; 200x333
# is not, so the graph must round the dynamic size to 192x320 and resample to
# it and back as Keras does.
CASES = [(1, 64, 128), (2, 64, 128), (1, 128, 192), (1, 200, 333)]

# Runs in a fresh interpreter: TensorFlow only, and proves it by sys.modules.
_SERVE = textwrap.dedent("""
    import json, sys
    import numpy as np
    import tensorflow as tf
    folder, inputs, outputs = sys.argv[1:]
    signature = tf.saved_model.load(folder).signatures["serving_default"]
    images = np.load(inputs)
    results = {}
    for case in sorted({name.split("/")[0] for name in images.files}):
        feed = {name.split("/")[1]: tf.constant(images[name]) for name in images.files
                if name.startswith(case + "/")}
        for key, value in signature(**feed).items():
            results[f"{case}/{key}"] = value.numpy()
    np.savez(outputs, **results)
    specs = signature.structured_input_signature[1]
    print(json.dumps({
        "inputs": {name: [spec.shape.rank, spec.dtype.name] for name, spec in specs.items()},
        "outputs": sorted(signature.structured_outputs),
        "pwoc3d_imported": any(m == "pwoc3d_keras" or m.startswith("pwoc3d_keras.")
                               for m in sys.modules),
    }))
""")


@pytest.fixture(scope="module")
def served(checkpoint, tmp_path_factory):
    """Export once, serve every case in one TensorFlow-only process."""
    folder = tmp_path_factory.mktemp("savedmodel")
    export = folder / "pwoc3d" / "1"
    export_pwoc3d(checkpoint, export, format="saved_model", verbose=False)
    cases = {f"case{i}": random_images(*case, seed=i) for i, case in enumerate(CASES)}
    inputs = folder / "inputs.npz"
    np.savez(inputs, **{f"{case}/{key}": image for case, images in cases.items()
                        for key, image in images.items()})
    outputs = folder / "outputs.npz"
    result = subprocess.run(
        [sys.executable, "-c", _SERVE, str(export), str(inputs), str(outputs)],
        capture_output=True, text=True, cwd=folder,
        env={"TF_CPP_MIN_LOG_LEVEL": "2", "PATH": "/usr/bin:/bin"},
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1]), cases, dict(np.load(outputs))


@pytest.fixture(scope="module")
def model(recipe_model):
    return recipe_model("occ")


def test_signature_has_the_named_dynamic_inputs_and_needs_no_pwoc3d(served):
    info, _, _ = served
    # Any rank: the graph checks it, and everything else, itself (test_savedmodel_checks.py).
    assert info["inputs"] == {key: [None, "float32"] for key in IMAGE_KEYS}
    assert info["outputs"] == ["occlusion", "scene_flow"]
    assert info["pwoc3d_imported"] is False


@pytest.mark.parametrize("index", range(len(CASES)))
def test_savedmodel_reproduces_keras(served, model, index):
    _, cases, results = served
    expected = model(cases[f"case{index}"], training=False)
    for key in ("scene_flow", "occlusion"):
        actual = results[f"case{index}/{key}"]
        assert_close(actual, keras.ops.convert_to_numpy(expected[key]), f"{CASES[index]} {key}")
