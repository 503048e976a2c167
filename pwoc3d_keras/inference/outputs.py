"""The files `pwoc3d predict` writes for each sample, planned before anything is written.

Per sample NAME, under the output folder:

    NAME.sfl                    u, v, d0, d1 in pixels (always)
    NAME_flow.png, NAME_d0.png, NAME_d1.png, NAME_occlusion_*.png (models with
    occlusion), NAME_overview.png
                                pictures, with `visualize` (`save_visualization`)
    NAME.ply                    points at t (metres, left t colours) with their
                                3D motion vx vy vz, with a `calibration`

and with `kitti_submission`, the KITTI 2015 tree `disp_0/`, `disp_1/`, `flow/`
NAME.png under that folder. Each file is written atomically; if writing a
sample fails, the files of that sample are removed so that none is left
inconsistent with the others.
"""

import contextlib
import dataclasses
import os

from pwoc3d_keras.contract import PRED_OCCLUSION, PRED_SCENE_FLOW
from pwoc3d_keras.io.kitti_submission import write_kitti_submission
from pwoc3d_keras.io.ply import write_ply
from pwoc3d_keras.io.sfl import write_sfl
from pwoc3d_keras.reconstruction import StereoCalibration, scene_flow_to_3d
from pwoc3d_keras.visualization import save_visualization
from pwoc3d_keras.visualization.figures import ROWS

_SUBMISSION_FOLDERS = ("disp_0", "disp_1", "flow")


@dataclasses.dataclass(frozen=True)
class OutputOptions:
    """What to write per sample.

    Attributes:
        folder: where `.sfl`, pictures and PLY files go.
        kitti_submission: root of a KITTI 2015 submission tree, or None.
        visualize: write the pictures of `save_visualization`.
        calibration: a `reconstruction.StereoCalibration` to write PLY point
            clouds with, or None for none.
    """

    folder: str
    kitti_submission: str | None = None
    visualize: bool = False
    calibration: StereoCalibration | None = None


def picture_keys(occlusion=False, ground_truth=False):
    """Keys of the pictures `save_visualization` writes (`NAME_KEY.png`), the overview last."""
    estimate, occlusion_row, error_row = ROWS
    keys = [key for key in estimate if key != "image"]
    keys += list(occlusion_row) if occlusion else []
    keys += list(error_row) if ground_truth else []
    return keys + ["overview"]


def planned_files(options, name, occlusion):
    """Every path written for sample `name`; `occlusion`: whether the model estimates it."""
    folder = os.fspath(options.folder)
    paths = [os.path.join(folder, f"{name}.sfl")]
    if options.visualize:
        paths += [os.path.join(folder, f"{name}_{key}.png") for key in picture_keys(occlusion)]
    if options.calibration is not None:
        paths.append(os.path.join(folder, f"{name}.ply"))
    if options.kitti_submission is not None:
        root = os.fspath(options.kitti_submission)
        paths += [os.path.join(root, sub, f"{name}.png") for sub in _SUBMISSION_FOLDERS]
    return paths


def existing_files(options, names, occlusion):
    """The planned paths of samples `names` that already exist, i.e. that writing would replace."""
    return [path for name in names for path in planned_files(options, name, occlusion) if os.path.lexists(path)]


def write_outputs(options, name, images, result):
    """Write every planned file of sample `name`; return their paths.

    `images`: the sample's dict of RGB `(height, width, 3)` in [0, 1];
    `result`: a `Predictor` result. On any error the sample's planned files
    are removed before the error propagates.
    """
    scene_flow = result[PRED_SCENE_FLOW]
    occlusion = result.get(PRED_OCCLUSION)
    folder = os.fspath(options.folder)
    try:
        write_sfl(os.path.join(folder, f"{name}.sfl"), scene_flow)
        if options.visualize:
            save_visualization(folder, name, images, scene_flow, occlusion)
        if options.calibration is not None:
            _write_point_cloud(os.path.join(folder, f"{name}.ply"), images, scene_flow, options.calibration)
        if options.kitti_submission is not None:
            write_kitti_submission(options.kitti_submission, name, scene_flow)
    except BaseException:
        remove_outputs(options, name, occlusion is not None)
        raise
    return planned_files(options, name, occlusion is not None)


def remove_outputs(options, name, occlusion):
    """Delete whichever planned files of sample `name` exist."""
    for path in planned_files(options, name, occlusion):
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)


def _write_point_cloud(path, images, scene_flow, calibration):
    points = scene_flow_to_3d(scene_flow, calibration.focal, calibration.baseline, calibration.principal_point)
    write_ply(path, points["points_t0"], images["left_t0"], points["motion"], points["valid"])
