"""score: the model's table row, and the occlusion figures of a model with masks."""

import numpy as np
import pytest

from pwoc3d_keras.contract import GT_OCCLUSION, OCCLUSION_VIEWS
from pwoc3d_keras.evaluation.opencv_baseline import OPENCV_ROW, opencv_scene_flow
from pwoc3d_keras.evaluation.scoring import MODEL_ROW, ZERO_ROW, score
from small_networks import small_model
from pwoc3d_keras.training.sources import dataset_split

pytestmark = pytest.mark.multibackend


@pytest.fixture(scope="module")
def scenes():
    return dataset_split("synthetic", "val", synthetic_shape=(2, 64, 128))


@pytest.mark.large_under("jax")
def test_a_fresh_full_model_scores_chance_occlusion(scenes):
    """Its masks are one constant (sigmoid(2)), so each mask's AUC is 1/2 and its best F1 predicts all occluded."""
    results = score(small_model("full"), scenes, verbose=0)
    ours = results[MODEL_ROW]
    for index, view in enumerate(OCCLUSION_VIEWS):
        occluded = np.mean([np.mean(scenes[i][GT_OCCLUSION][..., index] <= 0.5) for i in range(len(scenes))])
        assert ours[f"occlusion_auc_{view}"] == pytest.approx(0.5)
        assert ours[f"occlusion_f1_{view}"] == pytest.approx(2 * occluded / (occluded + 1), rel=1e-6)
    assert "occlusion_auc_right_t0" not in results[ZERO_ROW]


def test_models_without_masks_and_other_methods_have_no_occlusion_figures(scenes):
    results = score(small_model("basic"), scenes, methods={OPENCV_ROW: opencv_scene_flow},
                    verbose=0)
    assert list(results) == [MODEL_ROW, OPENCV_ROW, ZERO_ROW]
    assert not any(key.startswith("occlusion") for row in results.values() for key in row)
    # The classical baseline matches: far fewer outliers than zero motion on textured scenes.
    assert results[OPENCV_ROW]["outliers_sf"] < results[ZERO_ROW]["outliers_sf"]


def test_the_opencv_baseline_scores_frames_as_narrow_as_its_search_range():
    """64-px crops, as the tiny recipes of tests and the distributed runs train on: SGBM searches fewer disparities."""
    narrow = dataset_split("synthetic", "val", synthetic_shape=(1, 64, 64))
    estimate = opencv_scene_flow(narrow[0])
    assert estimate.shape == (64, 64, 4) and np.all(np.isfinite(estimate))
