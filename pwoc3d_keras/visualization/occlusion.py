"""Soft occlusion masks as grey images (1 = visible = white, 0 = occluded = black)."""

import numpy as np

from pwoc3d_keras.visualization import _checks, layout

# Captions of the channels of `contract.OCCLUSION_VIEWS`.
OCCLUSION_TITLES = ("visible in right t", "visible in left t+1", "visible in right t+1")


def occlusion_to_image(mask):
    """Grey uint8 RGB `(height, width, 3)` of a soft mask `(height, width)` in [0, 1].

    grey = round(255 * mask). Raises ValueError on NaN or values outside
    [0, 1], which a sigmoid output cannot produce.
    """
    mask = _checks.field(mask, "occlusion mask")
    if not np.all(np.isfinite(mask)) or mask.min() < 0 or mask.max() > 1:
        raise ValueError(
            f"occlusion mask must lie in [0, 1] without NaN, got range [{np.nanmin(mask)}, {np.nanmax(mask)}]"
        )
    grey = np.round(255 * mask).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def occlusion_tile(occlusion):
    """The three masks of `occlusion` `(height, width, 3)` side by side, captioned.

    Returns uint8 RGB; see `layout.grid` for the spacing.
    """
    occlusion = _checks.field(occlusion, "occlusion", channels=3)
    panels = [
        layout.caption(occlusion_to_image(occlusion[..., i]), title) for i, title in enumerate(OCCLUSION_TITLES)
    ]
    return layout.grid([panels])
