import numpy as np
import pytest

from pwoc3d_keras.contract import OCCLUSION_VIEWS
from pwoc3d_keras.evaluation.occlusion import (
    OcclusionEvaluator,
    bin_centres,
    format_occlusion_table,
    score_bins,
)


def brute_force_auc(scores, occluded):
    """Mann-Whitney: every (occluded, visible) pair, ties counted half."""
    positive, negative = scores[occluded], scores[~occluded]
    difference = positive[:, None] - negative[None, :]
    return (np.sum(difference > 0) + 0.5 * np.sum(difference == 0)) / difference.size


def brute_force_f1(scores, occluded):
    best = 0.0
    for threshold in np.unique(scores):
        predicted = scores >= threshold
        true_positive = np.sum(predicted & occluded)
        false_positive = np.sum(predicted & ~occluded)
        false_negative = np.sum(~predicted & occluded)
        best = max(best, 2 * true_positive / (2 * true_positive + false_positive + false_negative))
    return best


def on_bin_grid(scores):
    """Scores moved to their bin's centre, where the binned figures are exact."""
    return bin_centres()[score_bins(scores)]


def random_frame(rng, height=12, width=16):
    visibility = (rng.random((height, width, 3)) > 0.3).astype(np.float32)
    # Informative but imperfect masks: visible pixels lean towards 1.
    soft = np.clip(0.35 * visibility + 0.65 * rng.random((height, width, 3)), 0, 1)
    return visibility, (1.0 - on_bin_grid(1.0 - soft)).astype(np.float32)


def test_auc_and_f1_match_brute_force_pooled_over_frames():
    rng = np.random.default_rng(0)
    frames = [random_frame(rng) for _ in range(3)]
    evaluator = OcclusionEvaluator()
    for visibility, soft in frames:
        evaluator.update(visibility, soft)
    results = evaluator.results()
    for index, view in enumerate(OCCLUSION_VIEWS):
        scores = np.concatenate([(1.0 - soft[..., index]).ravel() for _, soft in frames])
        occluded = np.concatenate([(visibility[..., index] <= 0.5).ravel() for visibility, _ in frames])
        scores = on_bin_grid(scores)
        assert results[f"occlusion_auc_{view}"] == pytest.approx(brute_force_auc(scores, occluded), abs=1e-9)
        assert results[f"occlusion_f1_{view}"] == pytest.approx(brute_force_f1(scores, occluded), abs=1e-9)
        assert 0.6 < results[f"occlusion_auc_{view}"] < 0.95


def test_perfect_inverted_and_constant_masks():
    rng = np.random.default_rng(1)
    visibility = (rng.random((8, 8, 3)) > 0.5).astype(np.float32)
    cases = {"perfect": (visibility, 1.0, 1.0), "inverted": (1.0 - visibility, 0.0, None),
             "constant": (np.full_like(visibility, 0.5), 0.5, None)}
    for name, (soft, auc, f1) in cases.items():
        evaluator = OcclusionEvaluator()
        evaluator.update(visibility, soft)
        results = evaluator.results()
        assert results["occlusion_auc_left_t1"] == pytest.approx(auc), name
        if f1 is not None:
            assert results["occlusion_f1_left_t1"] == pytest.approx(f1), name
    occluded_share = np.mean(visibility[..., 1] <= 0.5)
    # A constant mask's best F1 predicts every pixel occluded.
    assert results["occlusion_f1_left_t1"] == pytest.approx(2 * occluded_share / (occluded_share + 1))


def test_masks_saturated_near_one_keep_their_ranking():
    """A trained network's masks: visibility within 1e-3 of 1 everywhere, a little lower where occluded."""
    rng = np.random.default_rng(2)
    visibility = (rng.random((16, 16, 3)) > 0.2).astype(np.float32)
    occluded_score = rng.uniform(2e-4, 5e-4, visibility.shape)
    visible_score = rng.uniform(1e-6, 1e-4, visibility.shape)
    soft = (1.0 - np.where(visibility > 0.5, visible_score, occluded_score)).astype(np.float32)
    evaluator = OcclusionEvaluator()
    evaluator.update(visibility, soft)
    scores = (1.0 - soft[..., 0]).ravel().astype(np.float64)
    occluded = (visibility[..., 0] <= 0.5).ravel()
    assert brute_force_auc(scores, occluded) == 1.0
    # Equal bins of [0, 1] counted all of these as one tie, an AUC of 0.5.
    assert evaluator.results()["occlusion_auc_right_t0"] > 0.999


def test_the_bins_follow_the_score_and_cover_its_whole_range():
    scores = np.array([0.0, 1e-9, 1e-6, 1e-3, 0.25, 0.5, 0.75, 1 - 1e-3, 1.0])
    bins = score_bins(scores)
    assert np.all(np.diff(bins) >= 0) and bins[0] == 0 and bins[-1] == len(bin_centres()) - 1
    assert np.all(np.diff(bins[2:-1]) > 0)
    centres = bin_centres()
    assert np.all(np.diff(centres) > 0) and np.all(score_bins(centres) == np.arange(len(centres)))


def test_low_resolution_masks_are_resized_to_the_ground_truth():
    visibility = np.ones((8, 16, 3), np.float32)
    visibility[:, :8] = 0.0
    soft = np.ones((2, 4, 3), np.float32)
    soft[:, :2] = 0.0
    evaluator = OcclusionEvaluator()
    evaluator.update(visibility, soft)
    # Bilinear resizing blurs only the two columns at the boundary.
    assert evaluator.results()["occlusion_auc_right_t0"] > 0.99


def test_a_view_without_occlusion_is_undefined_and_shown_as_na():
    evaluator = OcclusionEvaluator()
    evaluator.update(np.ones((4, 4, 3), np.float32), np.full((4, 4, 3), 0.9, np.float32))
    results = evaluator.results()
    assert np.isnan(results["occlusion_auc_right_t1"]) and np.isnan(results["occlusion_f1_right_t1"])
    table = format_occlusion_table({"PWOC-3D": results, "zero motion": {"epe_sf": 1.0}})
    assert "n/a" in table and "PWOC-3D" in table and "zero motion" not in table
    assert format_occlusion_table({"zero motion": {"epe_sf": 1.0}}) == ""


@pytest.mark.parametrize("visibility_shape, soft_shape", [((4, 4), (4, 4, 3)), ((4, 4, 3), (4, 4, 2))])
def test_wrong_shapes_are_named(visibility_shape, soft_shape):
    with pytest.raises(ValueError, match="shape"):
        OcclusionEvaluator().update(np.ones(visibility_shape), np.ones(soft_shape))
