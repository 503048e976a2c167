"""The estimate's own visibility (a z-buffer) against a NumPy loop and the synthetic scenes' true masks."""

import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.contract import GT_OCCLUSION, GT_SCENE_FLOW, OCCLUSION_VIEWS
from pwoc3d_keras.data.synthetic import SyntheticScenes
from pwoc3d_keras.layers.warp import warp_displacement
from pwoc3d_keras.models.pwoc3d import WARPED
from pwoc3d_keras.training.visibility import DEPTH_TOLERANCE, projected_visibility

pytestmark = pytest.mark.multibackend


def _visibility_reference(dx, dy, disparity):
    batch, height, width = dx.shape
    nearest = {}
    landing = np.empty(dx.shape, dtype=object)
    for b in range(batch):
        for y in range(height):
            for x in range(width):
                tx, ty = np.round(x + dx[b, y, x]), np.round(y + dy[b, y, x])
                if 0 <= tx <= width - 1 and 0 <= ty <= height - 1:
                    landing[b, y, x] = (b, ty, tx)
                    nearest[(b, ty, tx)] = max(nearest.get((b, ty, tx), -np.inf), disparity[b, y, x])
    visible = np.zeros(dx.shape)
    for index in np.ndindex(dx.shape):
        target = landing[index]
        visible[index] = target is not None and disparity[index] >= nearest[target] - DEPTH_TOLERANCE
    return visible


def test_projected_visibility_matches_a_z_buffer_loop():
    rng = np.random.default_rng(0)
    shape = (2, 9, 13)
    # Whole pixels plus a quarter keep every landing point off the rounding's ties.
    dx = (rng.integers(-4, 5, size=shape) + 0.25).astype(np.float32)
    dy = (rng.integers(-2, 3, size=shape) + 0.25).astype(np.float32)
    disparity = rng.uniform(0.0, 6.0, size=shape).astype(np.float32)
    actual = ops.convert_to_numpy(projected_visibility(*(ops.convert_to_tensor(a) for a in (dx, dy, disparity))))
    expected = _visibility_reference(dx, dy, disparity)
    np.testing.assert_array_equal(actual, expected)
    assert 0.2 < expected.mean() < 0.9


def test_from_the_true_scene_flow_it_finds_the_true_occlusions():
    """On the synthetic scenes, the z-buffer of the ground truth agrees with the rendered masks at >= 97 % of pixels."""
    scenes = SyntheticScenes(3, 128, 256, seed=5)
    for index in range(len(scenes)):
        sample = scenes[index]
        estimate = ops.convert_to_tensor(sample[GT_SCENE_FLOW][None] / 20.0)
        for channel, (view, mode) in enumerate(WARPED):
            dx, dy = warp_displacement(estimate, mode, 0)
            disparity = estimate[..., 2 if view == "right_t0" else 3] * 20.0
            visible = ops.convert_to_numpy(projected_visibility(dx, dy, disparity))[0]
            true = sample[GT_OCCLUSION][..., channel] > 0.5
            agreement = np.mean(visible.astype(bool) == true)
            assert agreement >= 0.97, (index, OCCLUSION_VIEWS[channel], agreement)
            # It finds most of the hidden pixels, not only the visible majority.
            assert np.mean(visible[~true] == 0) >= 0.85, (index, OCCLUSION_VIEWS[channel])
