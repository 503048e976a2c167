"""Soft occlusion masks as grey images (visible = white, occluded = black), on the whole scale or their own."""

import math

import numpy as np

from pwoc3d_keras.visualization import _checks, layout

# Captions of the channels of `contract.OCCLUSION_VIEWS`.
OCCLUSION_TITLES = ("visible in right t", "visible in left t+1", "visible in right t+1")
# The share of pixels at either end that `stretched_range` leaves out.
STRETCH_TAIL = 0.005


def occlusion_to_image(mask, value_range=(0.0, 1.0)):
    """Grey uint8 RGB `(height, width, 3)` of a soft mask `(height, width)` in [0, 1].

    grey = round(255 * (mask - low) / (high - low)), clipped, for
    `value_range` (low, high): black at low, white at high. The default shows
    the mask on its whole scale; `stretched_range(mask)` shows it on its own,
    where a network's masks often lie within a few hundredths (a flat grey on
    the whole scale). A range of zero width gives mid grey. Raises ValueError
    on NaN or values outside [0, 1], which a sigmoid output cannot produce.
    """
    mask = _checks.field(mask, "occlusion mask")
    if not np.all(np.isfinite(mask)) or mask.min() < 0 or mask.max() > 1:
        raise ValueError(
            f"occlusion mask must lie in [0, 1] without NaN, got range [{np.nanmin(mask)}, {np.nanmax(mask)}]"
        )
    low, high = (float(v) for v in value_range)
    if high > low:
        scaled = np.clip((mask - low) / (high - low), 0.0, 1.0)
    else:
        scaled = np.full(mask.shape, 0.5)
    grey = np.round(255 * scaled).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def stretched_range(mask, tail=STRETCH_TAIL):
    """(low, high): the mask's range without its `tail` share of pixels at either end (percentiles).

    A few pixels far from the rest would otherwise set the whole scale.
    """
    mask = _checks.field(mask, "occlusion mask")
    low, high = np.percentile(mask, [100 * tail, 100 * (1 - tail)])
    return float(low), float(high)


def range_caption(title, value_range):
    """`title` with the range black to white, e.g. "visible in right t, 0.861-0.902".

    With the decimals that give the range's width two significant digits
    (2 to 6 decimals).
    """
    low, high = value_range
    width = high - low
    decimals = 2 if width <= 0 else int(np.clip(1 - math.floor(math.log10(width)), 2, 6))
    return f"{title}, {low:.{decimals}f}-{high:.{decimals}f}"


def occlusion_tile(occlusion):
    """The three masks of `occlusion` `(height, width, 3)` side by side, each on its own range, captioned.

    Each mask is stretched to `stretched_range` and its caption gives that
    range (`range_caption`). Returns uint8 RGB; see `layout.grid` for the spacing.
    """
    occlusion = _checks.field(occlusion, "occlusion", channels=3)
    panels = []
    for i, title in enumerate(OCCLUSION_TITLES):
        value_range = stretched_range(occlusion[..., i])
        panels.append(layout.caption(occlusion_to_image(occlusion[..., i], value_range),
                                     range_caption(title, value_range)))
    return layout.grid([panels])
