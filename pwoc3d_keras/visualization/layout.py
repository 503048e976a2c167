"""Captioned panels and the grid that arranges them into one mosaic."""

import cv2
import numpy as np

BACKGROUND = (24, 24, 24)
CAPTION_COLOR = (235, 235, 235)
GAP = 4
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def caption(image, text):
    """Return uint8 RGB `image` `(height, width, 3)` with `text` in a strip above it.

    The strip (and so the text) scales with the panel width, about 1/28 of
    it, within [18, 40] px: readable on KITTI-sized panels without swamping
    small ones. A strip above, rather than text on the picture, keeps the
    text legible on any content and hides no pixel.
    """
    width = image.shape[1]
    strip_height = int(np.clip(round(width / 28), 18, 40))
    strip = np.full((strip_height, width, 3), BACKGROUND, dtype=np.uint8)
    thickness = 1 if strip_height < 30 else 2
    scale = cv2.getFontScaleFromHeight(_FONT, int(strip_height * 0.55), thickness)
    baseline = int(strip_height * 0.75)
    cv2.putText(strip, text, (6, baseline), _FONT, scale, CAPTION_COLOR, thickness, cv2.LINE_AA)
    return np.concatenate([strip, image], axis=0)


def fit_width(image, max_width, interpolation=cv2.INTER_AREA):
    """Shrink `image` `(height, width, 3)` to at most `max_width` columns, keeping its aspect."""
    height, width = image.shape[:2]
    if max_width is None or width <= max_width:
        return image
    size = (int(max_width), max(1, round(height * max_width / width)))
    return cv2.resize(image, size, interpolation=interpolation)


def grid(rows):
    """Arrange rows of equally sized uint8 RGB panels into one mosaic.

    `rows` is a list of lists of `(height, width, 3)` panels; short rows are
    padded with background on the right. Panels are separated by a `GAP`-px
    background border. Raises ValueError if the panels differ in size.
    """
    shapes = {panel.shape for row in rows for panel in row}
    if len(shapes) != 1:
        raise ValueError(f"all panels of a grid must share one shape, got {sorted(shapes)}")
    height, width, _ = shapes.pop()
    columns = max(len(row) for row in rows)
    mosaic = np.full(
        (GAP + len(rows) * (height + GAP), GAP + columns * (width + GAP), 3), BACKGROUND, dtype=np.uint8
    )
    for r, row in enumerate(rows):
        for c, panel in enumerate(row):
            top, left = GAP + r * (height + GAP), GAP + c * (width + GAP)
            mosaic[top : top + height, left : left + width] = panel
    return mosaic
