"""`pwoc3d visualize`: pictures of stored scene flow (.sfl), with error maps against ground truth."""

import argparse
import os
import pathlib

import numpy as np

from pwoc3d_keras.cli import EXIT_OK

_EPILOG = """\
outputs, per FILE.sfl named NAME:
  OUTDIR/NAME_flow.png       optical flow, Middlebury colour wheel
  OUTDIR/NAME_d0.png, NAME_d1.png
                             disparities at t and t+1 on one shared scale (KITTI colours)
  OUTDIR/NAME_outliers.png, NAME_error_flow.png, NAME_error_d0.png, NAME_error_d1.png
                             KITTI error maps, with --ground-truth
  OUTDIR/NAME_overview.png   all of them in one captioned mosaic (with the left image
                             when --images is given)

--images and --ground-truth take one file per FILE, in the same order. Unknown ground
truth follows the .sfl rules (|u| or |v| > 1e9, disparity <= 0). Everything is read and
checked before the first picture is written.

example:
  pwoc3d visualize results/000000_10.sfl -o pictures \\
      --images kitti/training/image_2/000000_10.png --ground-truth gt/000000_10.sfl
"""


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "visualize",
        help="draw pictures of stored scene flow (.sfl) results",
        description=(
            "Draw colour-coded flow and disparities of .sfl files, and KITTI error maps\n"
            "against ground truth."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("files", nargs="+", metavar="FILE.sfl", help="scene flow files (u, v, d0, d1 in pixels)")
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the pictures")
    parser.add_argument("--images", nargs="+", metavar="LEFT_T0", help="the left image at t of each FILE")
    parser.add_argument("--ground-truth", nargs="+", metavar="GT.sfl", help="ground truth .sfl of each FILE")
    parser.add_argument("--max-flow", type=float, metavar="X",
                        help="flow length in pixels at full colour saturation (default: the largest per file)")
    parser.add_argument("--max-disparity", type=float, metavar="Y",
                        help="disparity in pixels at the top of the colour scale (default: the largest per file)")
    parser.add_argument("--overwrite", action="store_true", help="replace pictures that exist")
    parser.set_defaults(run=run)


def run(args):
    from pwoc3d_keras.errors import PWOC3DError
    from pwoc3d_keras.inference.outputs import picture_keys
    from pwoc3d_keras.io.atomic import check_output_folder
    from pwoc3d_keras.visualization.figures import mosaic
    from pwoc3d_keras.visualization.saving import write_png

    jobs = _jobs(args)
    check_output_folder(args.output, "-o")
    for flag, value in (("--max-flow", args.max_flow), ("--max-disparity", args.max_disparity)):
        if value is not None and not value > 0:
            raise PWOC3DError(f"{flag} must be positive, got {value}")
    for job in jobs:
        _load(job)
    planned = [
        os.path.join(args.output, f"{job['name']}_{key}.png")
        for job in jobs
        for key in picture_keys(ground_truth=job["ground_truth"] is not None)
    ]
    existing = [path for path in planned if os.path.lexists(path)]
    if existing and not args.overwrite:
        shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        raise FileExistsError(f"{shown} exist; pass --overwrite to replace them")

    for job in jobs:
        panels = _panels(_load(job), args.max_flow, args.max_disparity)
        for key, panel in panels.items():
            if key != "image":
                write_png(os.path.join(args.output, f"{job['name']}_{key}.png"), panel.image)
        write_png(os.path.join(args.output, f"{job['name']}_overview.png"), mosaic(panels))
    print(f"wrote pictures of {len(jobs)} file(s) to {args.output}")
    return EXIT_OK


def _jobs(args):
    """One dict per FILE: its name and the paths of its image and ground truth (or None)."""
    from pwoc3d_keras.errors import PWOC3DError

    for flag, paths in (("--images", args.images), ("--ground-truth", args.ground_truth)):
        if paths is not None and len(paths) != len(args.files):
            raise PWOC3DError(f"{flag} needs one file per FILE.sfl: got {len(paths)} for {len(args.files)}")
    names = [pathlib.Path(path).stem for path in args.files]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise PWOC3DError(f"FILE.sfl names must differ, as they name the pictures; repeated: {duplicates}")
    count = len(args.files)
    return [
        {"name": name, "estimate": path, "image": image, "ground_truth": truth}
        for name, path, image, truth in zip(
            names, args.files, args.images or [None] * count, args.ground_truth or [None] * count
        )
    ]


def _load(job):
    """The arrays of a job, checked against each other; errors name the files and shapes."""
    from pwoc3d_keras.errors import PWOC3DError
    from pwoc3d_keras.io.images import read_image
    from pwoc3d_keras.io.sfl import read_sfl

    scene_flow = read_sfl(job["estimate"])
    arrays = {"estimate": scene_flow}
    for key, reader in (("image", read_image), ("ground_truth", read_sfl)):
        if job[key] is not None:
            arrays[key] = reader(job[key])
            if arrays[key].shape[:2] != scene_flow.shape[:2]:
                raise PWOC3DError(
                    f"{job[key]} is {arrays[key].shape[:2]} pixels but {job['estimate']} is {scene_flow.shape[:2]}"
                )
    return arrays


def _panels(arrays, max_flow, max_disparity):
    """The `scene_flow_panels` of one file, with the colour scales given on the command line."""
    from pwoc3d_keras.visualization import disparity_pair_to_color, flow_to_color, scene_flow_panels
    from pwoc3d_keras.visualization.figures import Panel

    scene_flow = arrays["estimate"]
    # scene_flow_panels always draws a left image; without one, draw on black and drop that panel.
    image = arrays.get("image", np.zeros(scene_flow.shape[:2] + (3,), np.uint8))
    panels = scene_flow_panels({"left_t0": image}, scene_flow, ground_truth=arrays.get("ground_truth"))
    if "image" not in arrays:
        del panels["image"]
    if max_flow is not None:
        flow = flow_to_color(scene_flow[..., :2], max_flow)
        panels["flow"] = Panel(f"optical flow, saturated at {max_flow:g} px", flow)
    if max_disparity is not None:
        d0, d1 = disparity_pair_to_color(scene_flow[..., 2], scene_flow[..., 3], max_disparity)
        panels["d0"] = Panel(f"disparity t (d0), 0-{max_disparity:g} px", d0)
        panels["d1"] = Panel(f"disparity t+1 (d1), 0-{max_disparity:g} px", d1)
    return panels
