"""`pwoc3d_keras.evaluation.kitti` against a per-pixel Python loop, in NumPy and in `keras.ops`."""

import math

import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.constants import KITTI_COMPONENTS
from pwoc3d_keras.evaluation.kitti import component_errors, is_outlier, outliers

pytestmark = pytest.mark.multibackend

SHAPE = (2, 3, 5)


def _naive_pixel(gt, valid, prediction):
    """{component: (error, outlier, valid)} of one pixel, from the KITTI definitions."""
    def outlier(error, magnitude):
        return error > 3.0 and error > 0.05 * magnitude

    d = [abs(gt[c] - prediction[c]) for c in range(4)]
    flow_error = math.hypot(gt[0] - prediction[0], gt[1] - prediction[1])
    known = [v > 0 for v in valid]
    result = {
        "D1": (d[2], outlier(d[2], abs(gt[2])), known[2]),
        "D2": (d[3], outlier(d[3], abs(gt[3])), known[3]),
        "Fl": (flow_error, outlier(flow_error, math.hypot(gt[0], gt[1])), known[0] and known[1]),
    }
    any_outlier = any(flag for _, flag, _ in result.values())
    sf_error = math.sqrt(sum((g - p) ** 2 for g, p in zip(gt, prediction)))
    result["SF"] = (sf_error, any_outlier, all(known))
    return result


def _random_frames():
    """Errors around the thresholds, so that every component has outliers and inliers."""
    rng = np.random.default_rng(3)
    gt = rng.normal(scale=20.0, size=SHAPE + (4,))
    prediction = gt + rng.normal(scale=4.0, size=gt.shape)
    valid = (rng.random(gt.shape) < 0.8).astype(np.float64)
    return gt, valid, prediction


def _naive(gt, valid, prediction):
    pixels = [(b, y, x) for b in range(SHAPE[0]) for y in range(SHAPE[1]) for x in range(SHAPE[2])]
    return {index: _naive_pixel(gt[index], valid[index], prediction[index]) for index in pixels}


def _check_against_naive(errors, flags, naive):
    for component in KITTI_COMPONENTS:
        error, magnitude, validity = errors[component]
        assert (magnitude is None) == (component == "SF")
        for index, expected in naive.items():
            expected_error, expected_outlier, expected_valid = expected[component]
            assert error[index] == pytest.approx(expected_error, rel=1e-5), (component, index)
            assert bool(flags[component][index]) == expected_outlier, (component, index)
            assert bool(validity[index]) == expected_valid, (component, index)


def test_numpy_matches_a_per_pixel_loop():
    gt, valid, prediction = _random_frames()
    errors = component_errors(gt, valid, prediction)
    flags = {component: outliers(errors, component) for component in KITTI_COMPONENTS}
    naive = _naive(gt, valid, prediction)
    _check_against_naive(errors, flags, naive)
    assert errors["SF"][0].dtype == np.float64
    # The frames exercise both sides of the rule, and SF outliers that only one component makes.
    for component in KITTI_COMPONENTS:
        assert 0 < np.count_nonzero(flags[component]) < flags[component].size, component
    assert np.any(flags["SF"] & ~flags["Fl"])


def test_keras_ops_matches_a_per_pixel_loop():
    gt, valid, prediction = (a.astype(np.float32) for a in _random_frames())
    errors = component_errors(*(ops.convert_to_tensor(a) for a in (gt, valid, prediction)), ops=ops)
    flags = {component: ops.convert_to_numpy(outliers(errors, component, ops)) for component in KITTI_COMPONENTS}
    errors = {
        component: tuple(None if part is None else ops.convert_to_numpy(part) for part in parts)
        for component, parts in errors.items()
    }
    _check_against_naive(errors, flags, _naive(gt, valid, prediction))


@pytest.mark.parametrize("error, magnitude, expected", [
    (3.0, 0.0, False),  # not above 3 px
    (3.5, 70.0, False),  # 5 % of 70 is 3.5: not above
    (3.5, 69.0, True),
    (100.0, 1000.0, True),
])
def test_the_outlier_rule_is_strict_on_both_thresholds(error, magnitude, expected):
    assert bool(is_outlier(np.float64(error), np.float64(magnitude))) == expected
    assert bool(ops.convert_to_numpy(is_outlier(ops.convert_to_tensor(error), ops.convert_to_tensor(magnitude),
                                                 ops))) == expected
