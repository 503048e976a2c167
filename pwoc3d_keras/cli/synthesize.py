"""`pwoc3d synthesize`: write built-in synthetic scenes to disk as stereo sequences, images only."""

import argparse
import ast
import os

from pwoc3d_keras.cli import EXIT_OK, whole_number

_EPILOG = """\
Each scene becomes a folder of two stereo frames, NAME/left/0.png, 1.png and
NAME/right/0.png, 1.png, without ground truth: what a stereo rig records. The
folder trains the self-supervised recipe and feeds `pwoc3d predict`:

  pwoc3d synthesize scenes --scenes 500
  pwoc3d train --recipe self-supervised --data-root scenes

--option sets a field of the scenes' SceneOptions (see
pwoc3d_keras/data/synthetic/scene.py) to a Python literal, e.g. smoother and
brighter-changing textures than the defaults:

  pwoc3d synthesize other --option texture_falloff="(1.5, 2.5)" --option illumination_change=3
"""


def scene_option(text):
    """An argparse type: NAME=VALUE with VALUE a Python literal; (name, value)."""
    name, equals, value = text.partition("=")
    if not equals or not name.isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number, tuple or other Python literal") from None


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "synthesize",
        help="write synthetic scenes as stereo sequences (images only)",
        description="Render the built-in synthetic scenes and write their images as two-frame stereo "
                    "sequences, one folder per scene, without ground truth.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("output", metavar="OUTDIR", help="folder to write into (must be empty or new)")
    parser.add_argument("--scenes", type=whole_number, default=200, metavar="N", help="scenes (default %(default)s)")
    parser.add_argument("--size", type=whole_number, nargs=2, default=(128, 256), metavar=("HEIGHT", "WIDTH"),
                        help="image size in pixels, each at least 64 (default 128 256)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scenes (default 0)")
    parser.add_argument("--option", type=scene_option, action="append", default=[], metavar="NAME=VALUE",
                        help="a scene option (repeatable; see below)")
    parser.set_defaults(run=run)


def run(args):
    import keras

    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.errors import PWOC3DError
    from pwoc3d_keras.io.atomic import check_output_folder
    from pwoc3d_keras.training.sources import SYNTHETIC_VALIDATION_SEED

    check_output_folder(args.output, "synthesize output")
    if os.path.isdir(args.output) and os.listdir(args.output):
        raise FileExistsError(f"{args.output} is not empty; choose a new or empty folder")
    if args.seed == SYNTHETIC_VALIDATION_SEED:
        raise PWOC3DError(f"seed {args.seed} is the held-out synthetic scenes' seed; choose another")
    height, width = args.size
    try:
        scenes = SyntheticScenes(args.scenes, height, width, seed=args.seed, **dict(args.option))
    except (ValueError, TypeError) as error:
        raise PWOC3DError(f"synthetic scenes: {error}") from None
    progress = keras.utils.Progbar(args.scenes, unit_name="scene")
    scenes.write_sequences(args.output, progress=progress.update)
    print(f"{args.scenes} scenes of {height}x{width} written to {args.output}")
    return EXIT_OK
