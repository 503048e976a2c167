"""Which pixels of left t are visible in another view, from the estimate's own geometry (no second network pass).

Self-supervised training compares left t with the other three images warped
onto it; where a pixel of left t is hidden in the other view, or leaves its
frame, that comparison is wrong and must not count. UnOS and UnFlow find those
pixels by running the network a second time, backwards (forward-backward and
left-right consistency). This module needs no second pass: the estimate
already says where every pixel of left t lands in each view (the displacement
of the warp) and how near it is there (its disparity, d0 at t and d1 at t+1).
Where several pixels land on one pixel, the nearest one (largest disparity)
is seen and the others are hidden, a z-buffer; a pixel that lands outside the
frame is hidden too.
"""

from keras import ops

# A pixel is seen if its disparity is within this many pixels (at its level) of the
# nearest one landing on the same pixel: neighbours on one surface land together
# where it is foreshortened, and none of them hides the others.
DEPTH_TOLERANCE = 0.5


def projected_visibility(dx, dy, disparity):
    """Visibility (1) or not (0) in the target view of each pixel of left t: (batch, height, width).

    Args:
        dx, dy: (batch, height, width) where each pixel lands in the target view,
            relative to its own position, in the level's pixels
            (`warp.warp_displacement`).
        disparity: (batch, height, width) its disparity in that view, in the
            same pixels (larger = nearer).

    With p(x) = round(x + (dx, dy)) the pixel it lands on:

        visible(x) = p(x) inside the frame  and  disparity(x) >= max over x' with p(x') = p(x)
                     of disparity(x') - 0.5

    Not differentiable (it is a weight, not a quantity to learn).
    """
    shape = ops.shape(dx)
    batch, height, width = shape[0], shape[1], shape[2]
    x = ops.round(ops.arange(width, dtype=dx.dtype)[None, None, :] + dx)
    y = ops.round(ops.arange(height, dtype=dy.dtype)[None, :, None] + dy)
    inside = (x >= 0) & (x <= ops.cast(width - 1, x.dtype)) & (y >= 0) & (y <= ops.cast(height - 1, y.dtype))
    # The landing pixel's index in the flattened batch; -1 (dropped by every backend's
    # segment reduction) for pixels that leave the frame.
    base = (ops.arange(batch, dtype="int32") * (height * width))[:, None, None]
    target = base + ops.cast(y, "int32") * width + ops.cast(x, "int32")
    target = ops.where(inside, target, -1)
    flat_target = ops.reshape(target, (-1,))
    flat_disparity = ops.reshape(disparity, (-1,))
    nearest = ops.segment_max(flat_disparity, flat_target, num_segments=batch * height * width)
    nearest_here = ops.reshape(ops.take(nearest, ops.maximum(flat_target, 0)), ops.shape(disparity))
    seen = inside & (disparity >= nearest_here - DEPTH_TOLERANCE)
    return ops.stop_gradient(ops.cast(seen, disparity.dtype))
