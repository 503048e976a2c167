"""Exports in a half precision: a bfloat16 SavedModel computes its convolutions in bfloat16, float32 in and out."""

import numpy as np
import pytest
import tensorflow as tf

from pwoc3d_keras.contract import PRED_SCENE_FLOW
from pwoc3d_keras.export import export_pwoc3d
from pwoc3d_keras.models import load_pwoc3d
from export_checks import random_images

pytestmark = pytest.mark.large


def _convolution_dtypes(concrete_function):
    """The dtypes of every convolution in a loaded signature, its nested functions included."""
    graph = concrete_function.graph.as_graph_def()
    nodes = list(graph.node) + [node for function in graph.library.function for node in function.node_def]
    return {tf.dtypes.as_dtype(node.attr["T"].type).name for node in nodes
            if node.op in ("Conv2D", "_FusedConv2D", "Conv2DBackpropInput")}


def test_a_bfloat16_saved_model_computes_in_bfloat16(recipe_checkpoint, tmp_path):
    model = load_pwoc3d(recipe_checkpoint("noocc"), dtype_policy="mixed_bfloat16")
    export_pwoc3d(model, tmp_path / "1", format="saved_model", verbose=False, dtype_policy="mixed_bfloat16")
    signature = tf.saved_model.load(str(tmp_path / "1")).signatures["serving_default"]
    assert _convolution_dtypes(signature) == {"bfloat16"}
    images = random_images(1, 64, 128)
    served = signature(**{key: tf.constant(value) for key, value in images.items()})[PRED_SCENE_FLOW]
    assert served.dtype == tf.float32
    expected = model.predict(images, verbose=0)[PRED_SCENE_FLOW]
    # The same bfloat16 graph: equal up to the rounding of one bfloat16 step here and there.
    np.testing.assert_allclose(served.numpy(), expected, rtol=0, atol=1e-2 * np.abs(expected).max())
