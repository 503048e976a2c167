"""int8 ONNX export: what is quantized, what stays float32, how close it stays to the authors' outputs."""

import os

import numpy as np
import onnx
import onnxruntime
import pytest

from pwoc3d_keras.cli import main
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.export import export_pwoc3d
from pwoc3d_keras.export.quantization import ESTIMATE_LAYERS, QUANTIZED_OPERATORS, quantize_int8
from export_checks import random_images
from recipe import SCENES, reference_outputs, scene_images
from small_networks import small_model


@pytest.mark.parametrize("request_, message", [
    ({"format": "saved_model", "quantize": "int8"}, "for ONNX exports from float32"),
    ({"format": "onnx", "quantize": "int8", "dtype_policy": "mixed_float16"}, "not onnx in mixed_float16"),
    ({"format": "onnx", "quantize": "int4"}, "quantize must be one of"),
])
def test_requests_int8_cannot_serve_are_refused_before_anything_is_read(tmp_path, request_, message):
    output = tmp_path / "pwoc3d.onnx"
    with pytest.raises(PWOC3DError, match=message):
        export_pwoc3d(tmp_path / "no-such-weights", output, verbose=False, **request_)
    assert os.listdir(tmp_path) == []


def test_the_command_refuses_int8_for_a_savedmodel_with_exit_2(tmp_path, capsys):
    assert main(["export", str(tmp_path / "weights"), "-o", str(tmp_path / "1"), "--quantize", "int8"]) == 2
    assert "--format onnx --precision float32" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


@pytest.fixture(scope="module")
def int8_file(onnx_file, tmp_path_factory):
    path = tmp_path_factory.mktemp("int8") / "pwoc3d-int8.onnx"
    quantize_int8(onnx_file, path)
    return path


def _weight_types(path):
    """{convolution node name: element type of the tensor its weights come from}."""
    graph = onnx.load(path).graph
    initializers = {tensor.name: tensor.data_type for tensor in graph.initializer}
    producers = {output: node for node in graph.node for output in node.output}
    types = {}
    for node in graph.node:
        if node.op_type in QUANTIZED_OPERATORS:
            weights = node.input[1]
            if weights in producers and producers[weights].op_type == "DequantizeLinear":
                weights = producers[weights].input[0]
            types[node.name] = initializers[weights]
    return types


def _estimates(names):
    return {name for name in names if any(f"/{layer}/" in name for layer in ESTIMATE_LAYERS)}


@pytest.mark.large
def test_every_convolution_but_the_estimates_has_int8_weights(onnx_file, int8_file):
    types = _weight_types(int8_file)
    estimates = _estimates(types)
    # Per level 6..2: the scene-flow estimate and three masks; their upsamplings at
    # levels 6..3; the context network's residual.
    assert len(estimates) == 5 * 4 + 4 * 4 + 1
    assert {types[name] for name in estimates} == {onnx.TensorProto.FLOAT}
    assert {types[name] for name in set(types) - estimates} == {onnx.TensorProto.INT8}
    assert set(types) == set(_weight_types(onnx_file))


@pytest.mark.large
@pytest.mark.parametrize("scene", SCENES)
def test_int8_stays_within_the_bounds_of_the_authors_outputs(int8_file, scene):
    """int8 vs the authors' scene flow: mean endpoint error under 2 % of the mean |scene flow|, no outlier.

    Measured 1.65 % on both scenes (benchmarks/int8_accuracy.py); float32 is at 1e-6 (test_onnx).
    """
    truth = reference_outputs()[f"occ_{scene}_prediction"]
    images = {key: value.astype(np.float32) for key, value in scene_images(scene).items()}
    session = onnxruntime.InferenceSession(str(int8_file), providers=["CPUExecutionProvider"])
    error = np.linalg.norm(session.run(["scene_flow"], images)[0][0] - truth, axis=-1)
    magnitude = np.linalg.norm(truth, axis=-1)
    assert 1e-3 * magnitude.mean() < error.mean() < 0.02 * magnitude.mean()
    # KITTI's outlier criterion on the whole 4-vector: > 3 px and > 5 % of its length.
    assert not np.any((error > 3.0) & (error > 0.05 * magnitude))


@pytest.mark.large
def test_the_command_writes_an_int8_model_that_onnxruntime_runs(tmp_path, capsys):
    weights = tmp_path / "small.keras"
    small_model().save(weights)
    output = tmp_path / "pwoc3d-int8.onnx"
    assert main(["export", str(weights), "-o", str(output), "--format", "onnx", "--quantize", "int8"]) == 0
    assert "(onnx, int8)" in capsys.readouterr().out
    assert sorted(os.listdir(tmp_path)) == ["pwoc3d-int8.onnx", "small.keras"]
    types = _weight_types(output)
    assert {types[name] for name in set(types) - _estimates(types)} == {onnx.TensorProto.INT8}
    session = onnxruntime.InferenceSession(str(output), providers=["CPUExecutionProvider"])
    scene_flow, occlusion = session.run(["scene_flow", "occlusion"], random_images(1, 64, 128))
    assert scene_flow.shape == (1, 64, 128, 4) and occlusion.shape == (1, 16, 32, 3)
    assert np.isfinite(scene_flow).all()


def test_the_command_offers_what_the_exporter_does():
    from pwoc3d_keras.cli import export as command
    from pwoc3d_keras.export import FORMATS
    from pwoc3d_keras.export.quantization import QUANTIZATIONS

    assert (command.FORMATS, command.QUANTIZATIONS) == (FORMATS, QUANTIZATIONS)
