"""Post-training static int8 quantization of an exported PWOC-3D ONNX graph (onnxruntime).

The convolutions and transposed convolutions of the feature pyramid, the
estimators and the context network compute in int8: weights per output
channel (signed), activations per tensor (unsigned, the pairing that x86
VNNI and AMX instructions multiply), in onnxruntime's QDQ form
(QuantizeLinear / DequantizeLinear pairs around float operators, which
onnxruntime fuses into integer kernels where it has them). Everything else
stays float32: the warps and cost volumes (sub-pixel positions and small
correlations, as under the half precisions), and every layer whose output is
an estimate, so that scene flow and occlusion masks keep float resolution
(`ESTIMATE_LAYERS`).

Activation ranges are calibrated (min and max) on `CALIBRATION_SCENES`
synthetic scenes rendered for the purpose (`CALIBRATION_SEED`, none of the
training or held-out scenes): images only, no ground truth.
"""

import contextlib
import importlib.util
import logging

import numpy as np

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.errors import PWOC3DError

QUANTIZATIONS = ("int8",)
# Layers whose output is an estimate (scene flow, its residual, a mask), kept float32.
ESTIMATE_LAYERS = ("conv_estimate", "upsample_estimate", "conv_mask", "upsample_mask", "context_network/conv7")
QUANTIZED_OPERATORS = ("Conv", "ConvTranspose")
CALIBRATION_SCENES = 8
CALIBRATION_SIZE = (128, 256)
CALIBRATION_SEED = 2_000_000


def require_onnxruntime():
    """Raise a PWOC3DError naming the package to install unless onnxruntime is importable."""
    if importlib.util.find_spec("onnxruntime") is None:
        raise PWOC3DError("int8 quantization needs onnxruntime, which quantizes and runs the ONNX file: "
                          "pip install 'pwoc3d-keras[onnx]' (or onnxruntime)")


def synthetic_calibration_images(count=CALIBRATION_SCENES, size=CALIBRATION_SIZE, seed=CALIBRATION_SEED):
    """`count` dicts {image key: (1, height, width, 3) float32}, synthetic scenes without their ground truth."""
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    scenes = SyntheticScenes(count, *size, seed=seed, sample_keys=IMAGE_KEYS)
    return [{key: scene[key][None].astype(np.float32) for key in IMAGE_KEYS} for scene in scenes]


def estimate_nodes(model_path):
    """Names of the convolution nodes of the ONNX file that compute an estimate (`ESTIMATE_LAYERS`)."""
    import onnx

    graph = onnx.load(model_path, load_external_data=False).graph
    return [node.name for node in graph.node
            if node.op_type in QUANTIZED_OPERATORS and any(f"/{layer}/" in node.name for layer in ESTIMATE_LAYERS)]


def quantize_int8(float_path, output_path, calibration_images=None):
    """Write the int8 version of the float32 ONNX file `float_path` at `output_path`.

    Args:
        float_path: a float32 PWOC-3D ONNX file (`write_onnx`).
        output_path: where to write the quantized model (no atomicity).
        calibration_images: dicts {image key: (batch, height, width, 3)
            float32} whose activations set the ranges; by default
            `synthetic_calibration_images()`.
    """
    require_onnxruntime()
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    images = synthetic_calibration_images() if calibration_images is None else list(calibration_images)
    if not images:
        raise PWOC3DError("int8 calibration needs at least one sample of images")
    excluded = estimate_nodes(float_path)
    if not excluded:
        raise PWOC3DError(f"{float_path} has no estimate convolutions named after {ESTIMATE_LAYERS}; "
                          "is it a PWOC-3D ONNX export?")

    class Calibration(CalibrationDataReader):
        def __init__(self):
            self.samples = iter(images)

        def get_next(self):
            return next(self.samples, None)

    with _without_preprocessing_advice():
        quantize_static(
            float_path, output_path, Calibration(), quant_format=QuantFormat.QDQ,
            op_types_to_quantize=list(QUANTIZED_OPERATORS), per_channel=True,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, nodes_to_exclude=excluded,
        )


@contextlib.contextmanager
def _without_preprocessing_advice():
    """Drop the root logger's "Please consider ... pre-processing" warnings of `quantize_static`.

    The pre-processing it advises (`quant_pre_process`) fails on this graph:
    its symbolic shape inference cannot follow the dynamic batch and size
    ("Incomplete symbolic shape inference", onnxruntime 1.32).
    """
    def advice(record):
        return not record.getMessage().startswith("Please consider")

    root = logging.getLogger()
    root.addFilter(advice)
    try:
        yield
    finally:
        root.removeFilter(advice)
