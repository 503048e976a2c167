"""Files written by save_visualization: names, RGB order on disk, no temporary leftovers."""

import os

import cv2
import numpy as np

from pwoc3d_keras.visualization import save_visualization, scene_flow_panels


def test_writes_every_panel_and_the_overview(tmp_path):
    rng = np.random.default_rng(2)
    images = {"left_t0": rng.uniform(0, 1, (8, 10, 3))}
    scene_flow = np.concatenate([rng.normal(0, 2, (8, 10, 2)), rng.uniform(1, 9, (8, 10, 2))], axis=-1)
    occlusion = rng.uniform(0, 1, (8, 10, 3))
    paths = save_visualization(tmp_path / "out", "frame", images, scene_flow, occlusion, scene_flow)
    names = [os.path.basename(p) for p in paths]
    assert names[:3] == ["frame_flow.png", "frame_d0.png", "frame_d1.png"]
    assert names[-1] == "frame_overview.png"
    assert {"frame_occlusion_right_t0.png", "frame_error_d1.png", "frame_outliers.png"} <= set(names)
    assert sorted(os.listdir(tmp_path / "out")) == sorted(names)
    panels = scene_flow_panels(images, scene_flow, occlusion, scene_flow)
    on_disk = cv2.cvtColor(cv2.imread(str(tmp_path / "out" / "frame_flow.png")), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(on_disk, panels["flow"].image)
