"""ONNX export: onnxruntime reproduces the Keras model at three sizes, one a multiple of neither 64 nor 2."""

import collections

import keras
import numpy as np
import onnx
import onnxruntime
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS
from export_checks import assert_close, random_images

pytestmark = pytest.mark.large

CASES = [(1, 64, 128), (2, 128, 192), (1, 200, 333)]


@pytest.fixture(scope="module")
def session(onnx_file):
    return onnxruntime.InferenceSession(str(onnx_file), providers=["CPUExecutionProvider"])


@pytest.fixture(scope="module")
def model(recipe_model):
    return recipe_model("occ")


def test_inputs_are_named_with_dynamic_batch_and_size(session):
    inputs = {i.name: i for i in session.get_inputs()}
    assert list(inputs) == list(IMAGE_KEYS)
    for spec in inputs.values():
        assert spec.type == "tensor(float)"
        # Dynamic axes are symbolic (strings) in onnxruntime, fixed ones ints.
        assert [isinstance(side, str) for side in spec.shape] == [True, True, True, False]
        assert spec.shape[3] == 3
    assert sorted(o.name for o in session.get_outputs()) == ["occlusion", "scene_flow"]


def test_the_cost_volumes_are_exported_in_their_stacked_form(onnx_file):
    """Per-offset channel sums (the sliced form, 81 ReduceSum a 2D volume) take tf2onnx three times as long."""
    ops = collections.Counter(node.op_type for node in onnx.load(str(onnx_file)).graph.node)
    assert ops["ReduceSum"] == 0
    assert ops["MatMul"] > 0


@pytest.mark.parametrize("case", CASES)
def test_onnxruntime_reproduces_keras(session, model, case):
    images = random_images(*case)
    names = [o.name for o in session.get_outputs()]
    actual = dict(zip(names, session.run(names, images)))
    expected = model(images, training=False)
    for key in names:
        assert_close(actual[key], keras.ops.convert_to_numpy(expected[key]), f"{case} {key}")
    assert actual["scene_flow"].dtype == np.float32
