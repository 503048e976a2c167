"""Block matching against NumPy loops and known motions written here."""

import numpy as np
import pytest
from keras import ops

from pwoc3d_keras.layers.cost_volume import displacements
from pwoc3d_keras.training.block_matching import best_offsets, census_costs, consistent, search_target

pytestmark = pytest.mark.multibackend


def test_census_costs_match_a_loop_over_offsets_with_the_view_zero_outside():
    rng = np.random.default_rng(2)
    signature = rng.uniform(-1, 1, (2, 5, 7, 4)).astype(np.float32)
    view = rng.uniform(-1, 1, (2, 5, 7, 4)).astype(np.float32)
    for offsets in (displacements(1, 2), [(0, -d) for d in range(4)]):
        costs = ops.convert_to_numpy(census_costs(ops.convert_to_tensor(signature), ops.convert_to_tensor(view),
                                                  offsets))
        assert costs.shape == (2, 5, 7, len(offsets))
        for k, (dy, dx) in enumerate(offsets):
            for y in range(5):
                for x in range(7):
                    inside = 0 <= y + dy < 5 and 0 <= x + dx < 7
                    other = view[:, y + dy, x + dx] if inside else np.zeros((2, 4), np.float32)
                    squared = (signature[:, y, x] - other) ** 2
                    np.testing.assert_allclose(costs[:, y, x, k], np.mean(squared / (0.1 + squared), axis=-1),
                                               atol=1e-6)


def test_best_offsets_find_the_minimum_of_a_paraboloid_to_a_sub_pixel():
    # Each pixel's costs are a paraboloid in the offset with its minimum at (a, b):
    # the parabolas through the least cost and its neighbours are exact.
    offsets = displacements(3, 2)
    rng = np.random.default_rng(3)
    minimum = rng.uniform(-2.4, 2.4, (1, 6, 8, 2)).astype(np.float32)
    table = np.asarray(offsets, np.float32)
    costs = np.sum((table[None, None, None] - minimum[..., None, :]) ** 2, axis=-1)
    found = ops.convert_to_numpy(best_offsets(ops.convert_to_tensor(costs), offsets, window=1))
    np.testing.assert_allclose(found, minimum, atol=1e-5)
    # A minimum beyond the searched offsets stops at the edge, unrefined along that axis.
    beyond = np.array([5.0, -1.3], np.float32)
    costs = np.sum((table - beyond) ** 2, axis=-1)[None, None, None]
    found = ops.convert_to_numpy(best_offsets(ops.convert_to_tensor(costs), offsets, window=1))[0, 0, 0]
    np.testing.assert_allclose(found, [3.0, -1.3], atol=1e-5)
    # The window averages the costs of the neighbours: one odd pixel follows the others.
    costs = np.broadcast_to(np.sum((table - np.array([1.0, 2.0])) ** 2, axis=-1), (1, 5, 5, len(offsets))).copy()
    costs[0, 2, 2] = np.sum((table - np.array([-2.0, -2.0])) ** 2, axis=-1) * 0.5
    found = ops.convert_to_numpy(best_offsets(ops.convert_to_tensor(costs.astype(np.float32)), offsets, window=3))
    np.testing.assert_allclose(found[0, 2, 2], [1.0, 2.0], atol=0.5)


@pytest.mark.large_under("jax")
def test_the_search_target_finds_a_known_motion_in_each_view():
    # Texture in 4 x 4 blocks plus fine noise; shifts by multiples of 4 px, so that
    # the level-2 images are the same texture shifted by whole pixels.
    rng = np.random.default_rng(4)
    left = np.kron(rng.random((32, 64, 3)), np.ones((4, 4, 1))) + 0.05 * rng.random((128, 256, 3))
    u, v, d0, d1 = 4, -4, 8, 12
    images = {
        "left_t0": left,
        "right_t0": np.roll(left, -d0, axis=1),
        "left_t1": np.roll(left, (v, u), axis=(0, 1)),
        "right_t1": np.roll(left, (v, u - d1), axis=(0, 1)),
    }
    images = {key: image[None].astype(np.float32) for key, image in images.items()}
    target, confidence = (ops.convert_to_numpy(t)[0] for t in search_target(images))
    target = target * 20.0
    assert target.shape == confidence.shape == (64, 128, 4)
    # Every view shows every pixel away from the border: the matches are sure there.
    assert confidence[16:-16, 24:-24].min() == 1.0
    # Away from the border (search range and census window), where np.roll wraps.
    error = np.abs(target[16:-16, 24:-24] - np.array([u, v, d0, d1], np.float32))
    # The parabolas' refinement moves an exact match by less than half a level-2 pixel (2 px).
    assert np.median(error) < 0.5 and error.max() < 2.0, (np.median(error, axis=(0, 1)), error.max(axis=(0, 1)))


def test_consistent_keeps_the_matches_that_come_back_inside_the_view():
    forward = np.zeros((1, 4, 6, 2), np.float32)
    forward[..., 1] = 2.0
    back = -forward
    sure = ops.convert_to_numpy(consistent(ops.convert_to_tensor(forward), ops.convert_to_tensor(back), 1.0))[0]
    # x + 2 leaves the 6 columns from x = 4 on.
    np.testing.assert_array_equal(sure, np.repeat([[1, 1, 1, 1, 0, 0]], 4, axis=0))
    # A match back that points 1.5 px off fails a tolerance of 1 and passes one of 2.
    back[..., 1] = -0.5
    for tolerance, expected in ((1.0, 0.0), (2.0, 1.0)):
        sure = ops.convert_to_numpy(consistent(ops.convert_to_tensor(forward), ops.convert_to_tensor(back),
                                               tolerance))[0]
        np.testing.assert_array_equal(sure[:, :4], expected)


def test_the_search_target_is_unsure_where_a_moving_square_hides_the_background():
    # A square of its own texture moves 16 px right over a still background: at
    # t + 1 it covers the 16 columns of background right of where it was.
    rng = np.random.default_rng(5)
    background = np.kron(rng.random((32, 64, 3)), np.ones((4, 4, 1)))
    square = np.kron(rng.random((12, 12, 3)), np.ones((4, 4, 1)))
    top, left, side, shift = 40, 96, 48, 16
    images = {}
    for key, offset in (("left_t0", 0), ("left_t1", shift)):
        image = background.copy()
        image[top:top + side, left + offset:left + offset + side] = square
        images[key] = image
    # No disparity: the right images are the left ones.
    images["right_t0"], images["right_t1"] = images["left_t0"], images["left_t1"]
    images = {key: image[None].astype(np.float32) for key, image in images.items()}
    target, confidence = (ops.convert_to_numpy(t)[0] for t in search_target(images))
    assert target.shape == confidence.shape == (64, 128, 4)
    # On the level-1 grid (half the size), away from the square's top and bottom edges.
    rows = slice((top + 8) // 2, (top + side - 8) // 2)
    hidden = confidence[rows, (left + side) // 2 + 1:(left + side + shift) // 2 - 1, 0]
    on_square = confidence[rows, (left + 8) // 2:(left + side - 8) // 2, 0]
    assert hidden.mean() < 0.2, hidden.mean()
    assert on_square.mean() > 0.9, on_square.mean()
    np.testing.assert_allclose(np.median(target[rows, (left + 8) // 2:(left + side - 8) // 2, 0]) * 20, shift,
                               atol=1.0)
    # Nothing moves between the left and right images: d0 is sure on the square too.
    assert confidence[rows, (left + 8) // 2:(left + side - 8) // 2, 2].mean() > 0.9
