"""Block matching of the four images: where each pixel of left t is in the other views, from the images alone.

The self-supervised loss's search term (`self_supervised.py`) pulls the
network's estimate towards these matches. Its view-synthesis term follows the
photometric error's gradient, which only sees a pixel or two around the
estimate; on fine textures that is not enough to find a motion of ten pixels
from the mean estimate a new network starts from. A search sees the whole
range: the census distance (`photometric.census_transform`) at every integer
offset, averaged over a window, and its least value, coarse to fine. Each
search also runs back, from the view to the reference, and a match counts
only where the match back returns to it (`consistent`): a pixel hidden in a
view has no right match there. docs/self-supervised.md has the figures.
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
# How far (in FINE_LEVEL pixels) a match and the match back may disagree for the
# pixel to count as seen in both images (`consistent`).
CONSISTENCY_TOLERANCE = 1.0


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


def refine(signature, view, offsets, start):
    """The offset (dy, dx) of each pixel of a reference image in `view`, searched near `start`: (batch, h, w, 2).

    `signature`: the reference's census signature (`census_transform`);
    `view`: (batch, height, width, 3); `start`: (batch, height, width, 2), the
    offsets found so far. The view is warped by `start` and `offsets` (integer)
    are searched around it.
    """
    warped = bilinear_warp(view, start[..., 1], start[..., 0])
    return start + best_offsets(census_costs(signature, census_transform(warped), offsets), offsets)


def consistent(forward, backward, tolerance):
    """1 where a match and the match back agree, else 0: (batch, height, width).

    `forward`: (batch, height, width, 2) offsets (dy, dx) of each pixel of a
    reference image in a view; `backward`: the offsets of the view's pixels in
    the reference. A pixel is consistent if its match lands inside the view
    and the view's match there comes back to it (the left-right check of
    stereo matching, the forward-backward check of optical flow):

        |forward(x) + backward(x + forward(x))| <= tolerance    (pixels)

    A pixel hidden in the view has no true match there: its match lands on
    whatever hides it, whose own match points elsewhere.
    """
    returned = bilinear_warp(backward, forward[..., 1], forward[..., 0])
    error = ops.sqrt(ops.sum(ops.square(forward + returned), axis=-1))
    shape = ops.shape(forward)
    x = ops.arange(shape[2], dtype=forward.dtype)[None, None, :] + forward[..., 1]
    y = ops.arange(shape[1], dtype=forward.dtype)[None, :, None] + forward[..., 0]
    inside = (x >= 0) & (x <= ops.cast(shape[2] - 1, x.dtype)) & (y >= 0) & (y <= ops.cast(shape[1] - 1, y.dtype))
    return ops.cast(inside & (error <= tolerance), forward.dtype)


def _finer(offset, size):
    """An offset field (batch, h, w, 2) in pixels of its level, on the grid of the level below, in its pixels."""
    return resize_bilinear(offset, size) * 2.0


def _searches():
    """Each search of `search_target`: name -> (reference, view, coarse offsets, refinement offsets).

    The "_back" searches match the view in the reference, for `consistent`.
    """
    # A pixel of left t at disparity d is d pixels to the left in the right image.
    leftwards = [(0, -d) for d in range(DISPARITY_RANGE + 1)]
    rightwards = [(0, d) for d in range(DISPARITY_RANGE + 1)]
    flow = displacements(FLOW_RANGE, 2)
    refine_stereo = [(0, d) for d in range(-REFINE_RANGE, REFINE_RANGE + 1)]
    refine_flow = displacements(REFINE_RANGE, 2)
    return {
        "stereo_t0": ("left_t0", "right_t0", leftwards, refine_stereo),
        "stereo_t0_back": ("right_t0", "left_t0", rightwards, refine_stereo),
        "flow": ("left_t0", "left_t1", flow, refine_flow),
        "flow_back": ("left_t1", "left_t0", flow, refine_flow),
        "stereo_t1": ("left_t1", "right_t1", leftwards, refine_stereo),
        "stereo_t1_back": ("right_t1", "left_t1", rightwards, refine_stereo),
    }


def search_target(images, coarse_level=COARSE_LEVEL, tolerance=CONSISTENCY_TOLERANCE):
    """Where block matching puts each pixel of left t, and where it is sure: two (batch, h, w, 4) at FINE_LEVEL.

    The target holds u, v, d0, d1 in full-resolution pixels / 20 (the
    network's estimates), without gradient. d0 is the stereo match of left t
    in right t, (u, v) the match in left t+1, and d1 the stereo match at t + 1
    of left t+1's pixel where the flow takes it (left t+1 in right t+1, read
    at (x + u, y + v)).

    The confidence is 1 where the match passes `consistent` with `tolerance`
    pixels of FINE_LEVEL and 0 elsewhere: the left-right check at t for d0,
    the forward-backward check for u and v, and for d1 both the flow's check
    and the left-right check at t + 1 where the flow lands. Most pixels that
    fail are hidden in a view, where no match is right.

    `images`: the model's input dict, (batch, H, W, 3) each; `coarse_level`:
    the level of the exhaustive search, whose ranges are in its pixels.
    """
    searches = _searches()
    found = {}
    for level in range(coarse_level, FINE_LEVEL - 1, -1):
        pyramid = {key: level_image(ops.cast(images[key], "float32"), level) for key in IMAGE_KEYS}
        size = ops.shape(pyramid["left_t0"])[1:3]
        # Each image is the reference of one or two searches and, unwarped, the view of
        # others at the coarse level: its signature is computed once.
        signatures = {key: census_transform(image) for key, image in pyramid.items()}
        for name, (reference, view, offsets, refinement) in searches.items():
            if level == coarse_level:
                costs = census_costs(signatures[reference], signatures[view], offsets)
                found[name] = best_offsets(costs, offsets)
            else:
                found[name] = refine(signatures[reference], pyramid[view], refinement, _finer(found[name], size))
    checked = {name: consistent(found[name], found[f"{name}_back"], tolerance)
               for name in ("stereo_t0", "flow", "stereo_t1")}
    u, v = found["flow"][..., 1], found["flow"][..., 0]
    at_t1 = bilinear_warp(ops.stack([-found["stereo_t1"][..., 1], checked["stereo_t1"]], axis=-1), u, v)
    d1_sure = checked["flow"] * ops.cast(at_t1[..., 1] > 0.5, "float32")
    target = ops.stack([u, v, -found["stereo_t0"][..., 1], at_t1[..., 0]], axis=-1)
    confidence = ops.stack([checked["flow"], checked["flow"], checked["stereo_t0"], d1_sure], axis=-1)
    return ops.stop_gradient(target * (2.0**FINE_LEVEL / ESTIMATE_SCALE)), ops.stop_gradient(confidence)
