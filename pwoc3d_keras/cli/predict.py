"""`pwoc3d predict`: scene flow for image quadruples, a KITTI folder or a stereo sequence."""

import argparse
import os
import sys

from pwoc3d_keras.cli import EXIT_FAILURE, EXIT_OK, add_precision_argument, dtype_policy, scale_factor, whole_number
from pwoc3d_keras.contract import PRED_OCCLUSION

_EPILOG = """\
inputs:
  four image files          left_t0 right_t0 left_t1 right_t1; named after left_t0
  a KITTI 2015 folder       training/ or testing/ (image_2/, image_3/ with NNNNNN_10.png
                            and NNNNNN_11.png), or the KITTI root if it holds only one of
                            them; samples are named NNNNNN_10
  a stereo sequence         a folder with left/ and right/ of equally named frames, sorted
                            by name (numbers compared as numbers); frames t and t+1 form
                            one sample named after frame t

outputs, per sample NAME:
  OUTDIR/NAME.sfl           u, v, d0, d1 in pixels (pwoc3d_keras.io.sfl.read_sfl reads it)
  --visualize               OUTDIR/NAME_flow.png, NAME_d0.png, NAME_d1.png (d0 and d1 on one
                            scale), NAME_occlusion_*.png (models with occlusion),
                            NAME_overview.png
  --ply                     OUTDIR/NAME.ply: points at t in metres, coloured by left t,
                            with their 3D motion vx, vy, vz
  --kitti-submission DIR    DIR/disp_0, DIR/disp_1, DIR/flow 16-bit PNGs, ready to zip

memory:
  Before anything is written, the peak memory of each input size is estimated and
  compared with the memory available (the system's, or a container's limit); a size
  that does not fit is refused, naming the need, what is available and a --scale or
  --max-pixels that fits. Those run the network on smaller images and bring the scene
  flow back to the input size (u, d0, d1 times the width ratio, v times the height
  ratio); they cost accuracy (docs/inference.md), and the occlusion maps stay at the
  size the network ran at.

All inputs are decoded and checked, and existing outputs refused (without --overwrite),
before the first file is written; each file is written whole or not at all. If a sample
fails later, the samples before it keep their files, its own files are removed, and the
command exits with status 1 naming it.

example:
  pwoc3d predict pwoc3d-kitti.keras kitti/testing -o results --batch-size 2 \\
      --kitti-submission submission --ply --kitti-calib calib_cam_to_cam.txt
"""


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "predict",
        help="estimate scene flow for images, a KITTI folder or a stereo sequence",
        description=(
            "Estimate stereo scene flow (u, v, d0, d1 in pixels, in the grid of left t)\n"
            "with a PWOC-3D model, for images of any size (at least 64x64)."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("weights", metavar="WEIGHTS",
                        help="a .keras model, .weights.h5 weights, an authors' checkpoint prefix, "
                             "a name of the published weights (kitti, ft3d; see 'pwoc3d weights'), "
                             "or an ONNX export (.onnx, from 'pwoc3d export --format onnx'), which "
                             "onnxruntime runs without Keras: the quickest start")
    parser.add_argument("inputs", nargs="+", metavar="INPUT", help="four image files, or one folder (see inputs)")
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the results")
    parser.add_argument("--batch-size", type=whole_number, default=1, metavar="N",
                        help="samples of equal size run through the model together (default: 1)")
    parser.add_argument("--scale", type=scale_factor, default=1.0, metavar="S",
                        help="run the network on the images resized by S in (0, 1] (default: 1, full size)")
    parser.add_argument("--max-pixels", type=whole_number, metavar="N",
                        help="run any frame of more than N pixels at N pixels, keeping its aspect ratio")
    parser.add_argument("--kitti-submission", metavar="DIR", help="also write a KITTI 2015 submission tree to DIR")
    parser.add_argument("--visualize", action="store_true", help="also write pictures of each result")
    ply = parser.add_argument_group("point clouds", "--ply needs the camera: --kitti-calib, or all three of "
                                    "--focal, --baseline, --principal-point")
    ply.add_argument("--ply", action="store_true", help="also write a PLY point cloud per sample")
    ply.add_argument("--focal", type=float, metavar="F", help="focal length in pixels")
    ply.add_argument("--baseline", type=float, metavar="B", help="stereo baseline in metres")
    ply.add_argument("--principal-point", type=float, nargs=2, metavar=("CX", "CY"), help="principal point in pixels")
    ply.add_argument("--kitti-calib", metavar="FILE", help="KITTI calib_cam_to_cam.txt to read the camera from")
    parser.add_argument("--overwrite", action="store_true", help="replace result files that exist")
    add_precision_argument(parser)
    parser.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.inference import OutputOptions, Predictor, check_samples, discover_samples, size_batches
    from pwoc3d_keras.inference.predictor import load_network
    from pwoc3d_keras.io.atomic import check_output_folder
    from pwoc3d_keras.io.folder_lock import folder_lock

    check_output_folder(args.output, "-o")
    if args.kitti_submission:
        check_output_folder(args.kitti_submission, "--kitti-submission")
    options = OutputOptions(args.output, args.kitti_submission, args.visualize, _calibration(args))
    samples = discover_samples(args.inputs)
    sizes = check_samples(samples)
    model = load_network(args.weights, dtype_policy=dtype_policy(args))
    predictor = Predictor(model, args.batch_size, scale=args.scale, max_pixels=args.max_pixels)
    # Every size is checked before the output folder is touched, so a size that cannot fit
    # stops the command before it writes anything.
    for batch in size_batches(sizes, args.batch_size):
        predictor.ensure_memory(*sizes[batch[0]], len(batch))
    # Held from the check for existing results to the last write, so that two
    # runs into one folder cannot both pass the check.
    with folder_lock(args.output, "pwoc3d predict -o"):
        return _predict(args, options, samples, sizes, predictor)


def _predict(args, options, samples, sizes, predictor):
    from pwoc3d_keras.cli.progress import Progress
    from pwoc3d_keras.inference import ImageSamples, existing_files, size_batches, write_outputs

    existing = existing_files(options, [sample.name for sample in samples], PRED_OCCLUSION in predictor.output_keys)
    if existing and not args.overwrite:
        shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        raise FileExistsError(f"{shown} exist; pass --overwrite to replace them")

    images = ImageSamples(samples)
    progress = Progress(len(samples), "sample")
    done = 0
    for batch in size_batches(sizes, args.batch_size):
        names = [samples[i].name for i in batch]
        try:
            loaded = [images[i] for i in batch]
            for i, sample, result in zip(batch, loaded, predictor.predict_batch(loaded)):
                write_outputs(options, samples[i].name, sample, result)
                done += 1
                progress.add(1)
        except Exception as error:  # noqa: BLE001 - the user needs to know which samples failed
            print(f"\npwoc3d predict: error: batch {', '.join(names)} failed: {error}; "
                  f"{done} of {len(samples)} samples written to {args.output}", file=sys.stderr)
            return EXIT_FAILURE
    print(f"wrote {done} samples to {args.output}"
          + (f" and a KITTI submission to {args.kitti_submission}" if args.kitti_submission else ""))
    return EXIT_OK


def _calibration(args):
    """The camera for --ply, or None; PWOC3DError on a missing, mixed or non-positive value."""
    from pwoc3d_keras.errors import PWOC3DError
    from pwoc3d_keras.io.kitti_calibration import read_kitti_calibration
    from pwoc3d_keras.reconstruction import StereoCalibration

    manual = {"--focal": args.focal, "--baseline": args.baseline, "--principal-point": args.principal_point}
    given = [flag for flag, value in manual.items() if value is not None]
    if not args.ply:
        if given or args.kitti_calib:
            raise PWOC3DError(f"{', '.join(given + (['--kitti-calib'] if args.kitti_calib else []))} "
                              f"given without --ply")
        return None
    if args.kitti_calib:
        if given:
            raise PWOC3DError(f"--kitti-calib and {', '.join(given)} exclude each other")
        if not os.path.isfile(args.kitti_calib):
            raise FileNotFoundError(f"calibration file not found: {args.kitti_calib}")
        return read_kitti_calibration(args.kitti_calib)
    missing = [flag for flag in manual if flag not in given]
    if missing:
        raise PWOC3DError(f"--ply needs --kitti-calib or all of --focal, --baseline, --principal-point; "
                          f"missing {', '.join(missing)}")
    for flag in ("--focal", "--baseline"):
        if not manual[flag] > 0:
            raise PWOC3DError(f"{flag} must be positive, got {manual[flag]}")
    return StereoCalibration(args.focal, tuple(args.principal_point), args.baseline)

