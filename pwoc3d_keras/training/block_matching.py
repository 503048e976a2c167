"""Block matching of the four images: where each pixel of left t is in the other views, from the images alone.

The self-supervised loss's search term (`self_supervised.py`) pulls the
network's estimate towards these matches. Its view-synthesis term follows the
photometric error's gradient, which only sees a pixel or two around the
estimate; on fine textures that is not enough to find a motion of ten pixels
from the mean estimate a new network starts from. A search sees the whole
range: the census distance (`photometric.census_transform`) at every integer
offset, averaged over a window, and its least value, coarse to fine.
docs/self-supervised.md has the figures.
"""

import numpy as np
from keras import ops

from pwoc3d_keras.constants import ESTIMATE_SCALE
from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.layers.cost_volume import displacements, shifted_groups
from pwoc3d_keras.layers.preprocessing import resize_bilinear
from pwoc3d_keras.layers.warp import bilinear_warp
from pwoc3d_keras.training.photometric import CENSUS_ROBUSTNESS, census_transform, level_image

# The exhaustive search runs at a coarse level (2 by default) over these
# offsets, in its pixels (at level 2, flow -24..24 px in x and y and disparity
# 0..40 px, twice that at level 3); each level finer, down to FINE_LEVEL,
# searches REFINE_RANGE pixels around the match of the level above.
COARSE_LEVEL = 2
FINE_LEVEL = 1
FLOW_RANGE = 6
DISPARITY_RANGE = 10
REFINE_RANGE = 2
# Side of the window the costs are averaged over.
AGGREGATION_WINDOW = 5


def census_costs(signature, view_signature, offsets):
    """The census distance of every pixel to the view's pixel at each offset: (batch, height, width, K).

        costs[b, y, x, k] = census_distance(signature[b, y, x], view_signature[b, y + dy_k, x + dx_k])

    `signature`, `view_signature`: (batch, height, width, n) census signatures;
    `offsets`: K (dy, dx) integer pairs (`cost_volume.displacements`), the view
    zero outside its map. A cost volume of census distances instead of dot
    products, built from the same shifted copies as `cost_volume.correlation`.
    """
    costs = []
    for shifted in shifted_groups(view_signature, offsets):
        squared = ops.square(signature[..., None, :] - shifted)
        costs.append(ops.mean(squared / (CENSUS_ROBUSTNESS + squared), axis=-1))
    return ops.concatenate(costs, axis=-1)


def best_offsets(costs, offsets, window=AGGREGATION_WINDOW):
    """The offset of least cost of every pixel, to a sub-pixel: (batch, height, width, 2) as (dy, dx).

    The costs are first averaged over a `window` x `window` neighbourhood (a
    block matcher's aggregation). The least one is refined along each axis by
    the parabola through it and its two neighbours in that axis,

        shift = (c_before - c_after) / (2 (c_before - 2 c_least + c_after)),  clipped to [-1/2, 1/2],

    and not refined where a neighbour is not searched or the parabola is not convex.
    """
    costs = ops.average_pool(costs, window, strides=1, padding="same")
    table = np.asarray(offsets, dtype="int64")
    best = ops.argmin(costs, axis=-1)[..., None]
    least = _cost_at(costs, np.arange(len(table)), best)
    refined = []
    for axis in (0, 1):
        before, after = (_neighbour_indices(table, axis, step) for step in (-1, 1))
        c_before, c_after = _cost_at(costs, before, best), _cost_at(costs, after, best)
        curvature = c_before - 2.0 * least + c_after
        refinable = ops.take(ops.convert_to_tensor((before >= 0) & (after >= 0)), best[..., 0]) & (curvature > 1e-6)
        shift = ops.where(refinable, (c_before - c_after) / (2.0 * ops.maximum(curvature, 1e-6)), 0.0)
        whole = ops.take(ops.convert_to_tensor(table[:, axis].astype("float32")), best[..., 0])
        refined.append(whole + ops.clip(shift, -0.5, 0.5))
    return ops.stack(refined, axis=-1)


def _neighbour_indices(table, axis, step):
    """For each offset of `table` (K, 2), the index of the offset `step` away along `axis`, or -1 if not searched."""
    index = {tuple(offset): k for k, offset in enumerate(table.tolist())}
    moved = table + step * np.eye(2, dtype=table.dtype)[axis]
    return np.array([index.get(tuple(offset), -1) for offset in moved.tolist()])


def _cost_at(costs, indices, best):
    """costs[..., indices[best]]: (batch, height, width), the cost of each pixel's `indices` entry of its best."""
    chosen = ops.take(ops.convert_to_tensor(np.maximum(indices, 0)), best)
    return ops.take_along_axis(costs, chosen, axis=-1)[..., 0]


def match(signature, view, offsets, start=None):
    """The offset (dy, dx) of each pixel of a reference image in `view`, in pixels: (batch, height, width, 2).

    `signature`: the reference's census signature (`census_transform`);
    `view`: (batch, height, width, 3); `offsets`: the integer offsets searched.
    With `start` (batch, height, width, 2), the view is first warped by it and
    the offsets are searched around it.
    """
    if start is not None:
        view = bilinear_warp(view, start[..., 1], start[..., 0])
    found = best_offsets(census_costs(signature, census_transform(view), offsets), offsets)
    return found if start is None else start + found


def _finer(offset, size):
    """An offset field (batch, h, w, 2) in pixels of its level, on the grid of the level below, in its pixels."""
    return resize_bilinear(offset, size) * 2.0


def search_target(images, coarse_level=COARSE_LEVEL):
    """Where block matching puts each pixel of left t: (batch, h, w, 4) u, v, d0, d1 at FINE_LEVEL.

    In full-resolution pixels / 20 (the network's estimates), without gradient.
    d0 is the stereo match of left t in right t, (u, v) the match in left t+1,
    and d1 the stereo match at t + 1 of left t+1's pixel where the flow takes
    it (left t+1 in right t+1, read at (x + u, y + v)).

    `images`: the model's input dict, (batch, H, W, 3) each; `coarse_level`:
    the level of the exhaustive search, whose ranges are in its pixels.
    """
    # A pixel of left t at disparity d is d pixels to the left in the right image.
    stereo_offsets = [(0, -d) for d in range(DISPARITY_RANGE + 1)]
    search = {"stereo_t0": stereo_offsets, "flow": displacements(FLOW_RANGE, 2), "stereo_t1": stereo_offsets}
    pairs = {"stereo_t0": ("left_t0", "right_t0"), "flow": ("left_t0", "left_t1"), "stereo_t1": ("left_t1", "right_t1")}
    refine = {"stereo_t0": [(0, d) for d in range(-REFINE_RANGE, REFINE_RANGE + 1)],
              "flow": displacements(REFINE_RANGE, 2)}
    refine["stereo_t1"] = refine["stereo_t0"]
    found = {}
    for level in range(coarse_level, FINE_LEVEL - 1, -1):
        pyramid = {key: level_image(ops.cast(images[key], "float32"), level) for key in IMAGE_KEYS}
        size = ops.shape(pyramid["left_t0"])[1:3]
        # left t is the reference of two searches: its signature is computed once.
        signatures = {key: census_transform(pyramid[key]) for key in ("left_t0", "left_t1")}
        for name, (reference, view) in pairs.items():
            if level == coarse_level:
                found[name] = match(signatures[reference], pyramid[view], search[name])
            else:
                found[name] = match(signatures[reference], pyramid[view], refine[name], _finer(found[name], size))
    u, v = found["flow"][..., 1], found["flow"][..., 0]
    d1 = bilinear_warp(-found["stereo_t1"][..., 1:], u, v)[..., 0]
    target = ops.stack([u, v, -found["stereo_t0"][..., 1], d1], axis=-1)
    return ops.stop_gradient(target * (2.0**FINE_LEVEL / ESTIMATE_SCALE))
