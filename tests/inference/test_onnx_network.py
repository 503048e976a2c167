"""Tests of `pwoc3d_keras/inference/onnx_network.py`: an ONNX export predicts as its Keras model does,
files that are not PWOC-3D exports are named, and `pwoc3d predict` of one runs without Keras.

The default tier uses a tiny graph written by hand, with PWOC-3D's inputs and
outputs, whose scene flow is left t0's three channels and right t0's first:
what `Predictor` and the command do around the network is checked against
that. The large tier runs the recipe checkpoint's real export.
"""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.inference import MemoryNeedError, Predictor, memory
from pwoc3d_keras.inference.onnx_network import OnnxNetwork
from pwoc3d_keras.inference.predictor import load_network
from pwoc3d_keras.io.images import read_image
from pwoc3d_keras.io.sfl import read_sfl


def _write_graph(path, inputs=IMAGE_KEYS):
    """A graph of `inputs` (batch, height, width, 3) returning "scene_flow" = inputs[0] and inputs[1]'s channel 0."""
    specs = [helper.make_tensor_value_info(key, TensorProto.FLOAT, ["batch", "height", "width", 3]) for key in inputs]
    output = helper.make_tensor_value_info("scene_flow", TensorProto.FLOAT, ["batch", "height", "width", 4])
    constants = [helper.make_tensor(name, TensorProto.INT64, [1], [value])
                 for name, value in (("start", 0), ("end", 1), ("axis", 3))]
    nodes = [helper.make_node("Slice", [inputs[1 % len(inputs)], "start", "end", "axis"], ["first_channel"]),
             helper.make_node("Concat", [inputs[0], "first_channel"], ["scene_flow"], axis=3)]
    graph = helper.make_graph(nodes, "tiny", specs, [output], initializer=constants)
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))
    return path


def _expected(images):
    return np.concatenate([images[IMAGE_KEYS[0]], images[IMAGE_KEYS[1]][..., :1]], axis=-1)


def _samples(count, height, width, seed=0):
    rng = np.random.default_rng(seed)
    return [{key: rng.uniform(0, 1, (height, width, 3)).astype(np.float32) for key in IMAGE_KEYS}
            for _ in range(count)]


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory):
    return _write_graph(tmp_path_factory.mktemp("tiny") / "tiny.onnx")


def test_the_network_returns_its_outputs_by_name(tiny_onnx):
    network = OnnxNetwork(tiny_onnx)
    images = {key: np.stack([sample[key] for sample in _samples(2, 64, 96)]) for key in IMAGE_KEYS}
    outputs = network(images)
    assert network.output_keys == ("scene_flow",) and set(outputs) == {"scene_flow"}
    np.testing.assert_array_equal(outputs["scene_flow"], _expected(images))


def test_a_predictor_of_an_onnx_file_batches_and_rescales_as_for_a_keras_model(tiny_onnx):
    predictor = Predictor.from_file(tiny_onnx, batch_size=2, scale=0.5)
    samples = _samples(3, 128, 192)
    results = predictor.predict(samples)
    assert predictor.output_keys == ("scene_flow",)
    for sample, result in zip(samples, results):
        small = {key: cv2.resize(image, (96, 64), interpolation=cv2.INTER_AREA) for key, image in sample.items()}
        # Back at 128x192: every component is a horizontal or vertical distance, twice as long.
        expected = 2.0 * cv2.resize(_expected(small), (192, 128), interpolation=cv2.INTER_LINEAR)
        assert result["scene_flow"].shape == (128, 192, 4)
        np.testing.assert_allclose(result["scene_flow"], expected, rtol=1e-6, atol=1e-6)


def test_files_that_are_not_pwoc3d_exports_are_refused_naming_them(tmp_path):
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"these bytes are no protobuf")
    with pytest.raises(PWOC3DError, match=f"{garbage} is not an ONNX file onnxruntime can run"):
        OnnxNetwork(garbage)
    other = _write_graph(tmp_path / "classifier.onnx", inputs=("image",))
    with pytest.raises(PWOC3DError, match=rf"{other} is not a PWOC-3D export: it takes \['image'\]"):
        OnnxNetwork(other)
    with pytest.raises(FileNotFoundError, match="ONNX file not found: .*absent.onnx"):
        OnnxNetwork(tmp_path / "absent.onnx")


def test_an_onnx_file_takes_no_dtype_policy(tiny_onnx):
    assert isinstance(load_network(tiny_onnx, "float32"), OnnxNetwork)
    with pytest.raises(PWOC3DError, match="computes in the precision it was exported in"):
        load_network(tiny_onnx, "mixed_bfloat16")


def test_the_memory_check_counts_onnxruntime_and_the_file(tiny_onnx, monkeypatch):
    network = OnnxNetwork(tiny_onnx)
    assert memory.fixed_bytes(network) == memory.RUNTIME_BYTES["onnxruntime"] + os.path.getsize(tiny_onnx)
    assert memory.bytes_per_pixel(network) == memory.BYTES_PER_PIXEL["onnxruntime"]["float32"]
    monkeypatch.setattr(memory, "available_bytes", lambda: 8 * memory.GIB)
    monkeypatch.setattr(memory, "resident_bytes", lambda: memory.GIB // 10)
    predictor = Predictor(network)
    predictor.ensure_memory(375, 1242, 1)
    with pytest.raises(MemoryNeedError, match="a frame of 4000x6000 would need about .* run it at a smaller size"):
        predictor.ensure_memory(4000, 6000, 1)


_COMMAND = """
import json, sys
from pwoc3d_keras.cli import main
status = main(sys.argv[1:])
print(json.dumps({"status": status, "imported": [name for name in ("keras", "tensorflow", "jax", "torch")
                                                 if name in sys.modules]}))
"""


def test_predict_runs_an_onnx_file_without_importing_keras(tiny_onnx, tmp_path):
    sample = _samples(1, 64, 128)[0]
    images = []
    for key in IMAGE_KEYS:
        images.append(str(tmp_path / f"{key}.png"))
        cv2.imwrite(images[-1], cv2.cvtColor(np.rint(sample[key] * 255).astype(np.uint8), cv2.COLOR_RGB2BGR))
    result = subprocess.run([sys.executable, "-c", _COMMAND, "predict", str(tiny_onnx), *images,
                             "-o", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads(result.stdout.strip().splitlines()[-1]) == {"status": 0, "imported": []}
    read = {key: read_image(path) for key, path in zip(IMAGE_KEYS, images)}
    np.testing.assert_allclose(read_sfl(str(tmp_path / "out" / "left_t0.sfl")), _expected(read), atol=1e-6)


def test_predict_refuses_a_precision_for_an_onnx_file(tiny_onnx, tmp_path, capsys):
    from pwoc3d_keras.cli import EXIT_USAGE, main

    images = [str(tmp_path / f"{key}.png") for key in IMAGE_KEYS]
    for path in images:
        cv2.imwrite(path, np.zeros((64, 64, 3), np.uint8))
    argv = ["predict", str(tiny_onnx), *images, "-o", str(tmp_path / "out"), "--precision", "float16"]
    assert main(argv) == EXIT_USAGE
    assert "computes in the precision it was exported in" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.large
def test_the_recipe_export_predicts_what_its_keras_model_does(onnx_file, recipe_model, recipe_scenes):
    onnx_predictor, keras_predictor = Predictor(OnnxNetwork(onnx_file)), Predictor(recipe_model("occ"))
    assert onnx_predictor.output_keys == keras_predictor.output_keys == ("scene_flow", "occlusion")
    for scene, images in recipe_scenes.items():
        sample = {key: image[0] for key, image in images.items()}
        (got,), (expected,) = onnx_predictor.predict([sample]), keras_predictor.predict([sample])
        for key in expected:
            # The parity tests' bound, relative to each output's largest value.
            bound = 1e-4 * np.abs(expected[key]).max()
            np.testing.assert_allclose(got[key], expected[key], atol=bound, err_msg=f"{scene} {key}")
