"""The `pwoc3d` command: convert, train, evaluate, predict, visualize, export, weights, synthesize.

Each subcommand lives in its own module with `add_parser(subparsers)` and
`run(args) -> int`. Exit codes: 0 success, 1 runtime failure, 2 bad usage or
bad input (a missing file, weights of another network, an existing output
without --overwrite). Published weights that cannot be downloaded are a runtime
failure (1).
"""

import argparse
import importlib
import math
import os
import sys

SUBCOMMANDS = ("convert", "train", "evaluate", "predict", "visualize", "export", "weights", "synthesize")
EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


def whole_number(text):
    """An argparse type: an integer >= 1; argparse names the flag in its refusal."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _finite(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def non_negative(text):
    """An argparse type: a finite number >= 0 (no nan, no inf)."""
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def scale_factor(text):
    """An argparse type: a finite number in (0, 1]."""
    value = _finite(text)
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return value


def add_precision_argument(parser):
    """`--precision`, the dtype the convolutions compute in; `run` reads it with `dtype_policy(args)`."""
    from pwoc3d_keras.constants import PRECISIONS

    parser.add_argument("--precision", choices=tuple(PRECISIONS), default="float32",
                        help="dtype the convolutions compute in (default %(default)s); bfloat16 and float16 are "
                             "Keras' mixed_bfloat16 and mixed_float16 policies: float32 weights, warps, cost "
                             "volumes and outputs (see docs/precision.md)")


def dtype_policy(args, runs_here=True):
    """The Keras policy of `--precision`; warns on stderr when bfloat16 would be slower on this machine.

    `runs_here`: False for a model that runs elsewhere (an export).
    """
    from pwoc3d_keras.constants import PRECISIONS

    if runs_here and args.precision == "bfloat16":
        # Imports Keras: not for the other precisions, which an ONNX file's command runs without it.
        from pwoc3d_keras.models.precision import slow_bfloat16_reason

        reason = slow_bfloat16_reason()
        if reason:
            print(f"pwoc3d: warning: {reason}", file=sys.stderr)
    return PRECISIONS[args.precision]


def build_parser():
    parser = argparse.ArgumentParser(
        prog="pwoc3d",
        description=(
            "PWOC-3D stereo scene flow (u, v, d0, d1 from left/right images at t and t+1) "
            "in Keras 3. Set KERAS_BACKEND=tensorflow|jax|torch to choose the backend."
        ),
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"pwoc3d_keras.cli.{name}")
        module.add_parser(subparsers)
    return parser


def main(argv=None):
    # The start-up lines are INFO lines: shown only to a user who asks for INFO.
    if os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2") != "0":
        from pwoc3d_keras.cli.tensorflow_logs import hide_start_up_lines

        hide_start_up_lines()
    args = build_parser().parse_args(argv)
    from pwoc3d_keras.errors import DownloadError, PWOC3DError

    try:
        return args.run(args)
    except DownloadError as error:
        print(f"pwoc3d {args.command}: error: {error}", file=sys.stderr)
        return EXIT_FAILURE
    except (PWOC3DError, FileNotFoundError, FileExistsError) as error:
        print(f"pwoc3d {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:
        from pwoc3d_keras.errors import StorageError
        from pwoc3d_keras.io.atomic import is_storage_error

        if not is_storage_error(error):
            raise
        # A full disk, a file-size limit, no permission, a read-only file system.
        named = error if isinstance(error, StorageError) else f"{error.filename}: {os.strerror(error.errno)}"
        print(f"pwoc3d {args.command}: error: {named}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"pwoc3d {args.command}: interrupted", file=sys.stderr)
        return 130
