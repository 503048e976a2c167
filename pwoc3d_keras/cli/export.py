"""`pwoc3d export`: PWOC-3D weights to a SavedModel, an ONNX file or a .keras file."""

from pwoc3d_keras.cli import EXIT_OK, add_precision_argument, dtype_policy, whole_number

# pwoc3d_keras.export.FORMATS and export.quantization.QUANTIZATIONS, spelled
# out so that `pwoc3d --help` does not load TensorFlow.
FORMATS = ("saved_model", "onnx", "keras")
QUANTIZATIONS = ("int8",)


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "export",
        help="export for serving: TF SavedModel, ONNX or .keras",
        description=(
            "Export PWOC-3D for inference outside this package. 'saved_model' writes a "
            "TensorFlow SavedModel folder for TF Serving (signature 'serving_default', "
            "inputs left_t0, right_t0, left_t1, right_t1 of shape [batch, height, width, 3], "
            "RGB in [0, 1], any batch and size; outputs 'scene_flow' in pixels and, for the "
            "full model, 'occlusion'). 'onnx' writes the same graph as an ONNX file for "
            "onnxruntime. 'keras' writes a whole Keras model (.keras). Graph exports always "
            "run on the TensorFlow backend (in a child process under JAX or PyTorch). "
            "--precision sets what the convolutions compute in; inputs and outputs are float32 "
            "either way, and ONNX takes float32 or float16, not bfloat16. The output is written "
            "to a temporary path and renamed when complete. See docs/serving.md and docs/precision.md."
        ),
    )
    parser.add_argument(
        "weights",
        help="a .keras model, .weights.h5 weights, an authors' checkpoint "
             "(prefix, .index file or folder), or a name of the published weights "
             "(kitti, ft3d; see 'pwoc3d weights')",
    )
    parser.add_argument(
        "-o", "--output", required=True,
        help="the SavedModel folder (for TF Serving: models/pwoc3d/1), or the .onnx / .keras file",
    )
    parser.add_argument(
        "--format", choices=FORMATS, default="saved_model",
        help="what to write (default: %(default)s)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the output if it exists")
    parser.add_argument(
        "--opset", type=whole_number, default=None,
        help="ONNX opset version (default: 17, which onnxruntime >= 1.11 reads; "
             "ignored by the other formats)",
    )
    parser.add_argument(
        "--quantize", choices=QUANTIZATIONS, default=None,
        help="ONNX only, from float32: compute the convolutions in int8 (weights per channel, "
             "activations calibrated on synthetic scenes), the warps, cost volumes and estimates "
             "in float32; needs onnxruntime (pip install 'pwoc3d-keras[onnx]'). "
             "See docs/serving.md for its speed and accuracy",
    )
    add_precision_argument(parser)
    parser.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.export import export_pwoc3d

    output = export_pwoc3d(
        args.weights, args.output, format=args.format, overwrite=args.overwrite, opset=args.opset,
        dtype_policy=dtype_policy(args, runs_here=False), quantize=args.quantize,
    )
    print(f"wrote {output} ({args.format}, {args.quantize or args.precision})")
    return EXIT_OK
