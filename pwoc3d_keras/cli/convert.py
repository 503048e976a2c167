"""`pwoc3d convert`: the authors' TF2 checkpoint to Keras weights or a .keras model."""

import os

import numpy as np

from pwoc3d_keras.cli import EXIT_OK


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "convert",
        help="convert an authors' checkpoint to .weights.h5 or .keras",
        description=(
            "Read a checkpoint of the authors' TensorFlow 2 implementation "
            "(NAME.index + NAME.data-00000-of-00001, as published for KITTI and "
            "FlyingThings3D) and write it as Keras weights (.weights.h5) or a whole "
            "Keras model (.keras). The variant (with or without occlusion) and the "
            "mean pixel are taken from the checkpoint."
        ),
    )
    parser.add_argument("checkpoint", help="checkpoint prefix (e.g. data/pwoc3d-kitti), its .index file, its folder, "
                             "or a name of the published weights (kitti, ft3d; see 'pwoc3d weights')")
    parser.add_argument("-o", "--output", required=True, help="output file ending in .weights.h5 or .keras")
    parser.add_argument("--overwrite", action="store_true", help="replace the output if it exists")
    parser.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.errors import PWOC3DError
    from pwoc3d_keras.io.atomic import atomic_path, check_output_folder
    from pwoc3d_keras.io.keras_weights import write_weights
    from pwoc3d_keras.models import load_pwoc3d

    if not args.output.endswith((".weights.h5", ".keras")):
        raise PWOC3DError(f"output must end in .weights.h5 or .keras, got {args.output}")
    if os.path.exists(args.output) and not args.overwrite:
        raise FileExistsError(f"{args.output} exists; pass --overwrite to replace it")
    if os.path.isdir(args.output):
        raise PWOC3DError(f"-o {args.output} is a folder; the output is a single file")
    check_output_folder(os.path.dirname(os.path.abspath(args.output)), "the folder of -o")
    model = load_pwoc3d(args.checkpoint)
    with atomic_path(args.output) as tmp:
        if args.output.endswith(".weights.h5"):
            write_weights(model, tmp)
        else:
            model.save(tmp)
    trainable = sum(int(np.prod(w.shape)) for w in model.trainable_weights)
    print(f"wrote {args.output} (PWOC-3D {model.pwoc3d_config.variant}, "
          f"{trainable:,} trainable parameters)")
    return EXIT_OK
