"""Optical flow as colour: the colour-wheel coding of Baker et al. (Middlebury).

The wheel is 55 colours on the hue circle, in segments red->yellow (15),
yellow->green (6), green->cyan (4), cyan->blue (11), blue->magenta (13) and
magenta->red (6), each a linear ramp of one RGB channel in steps of 255 / n
(truncated to integers, as in the Middlebury `colorcode.cpp`).

For a flow vector (u, v) normalised by `max_flow` to radius r:

    a   = atan2(-v, -u) / pi               in [-1, 1]
    k   = (a + 1) / 2 * (55 - 1)           fractional wheel index
    c   = (1 - f) * wheel[floor(k)] + f * wheel[floor(k) + 1],   f = k - floor(k)
    rgb = 1 - r * (1 - c)   if r <= 1      (white at rest, full colour at r = 1)
          0.75 * c          if r > 1       (darkened: beyond the scale)

and the byte is floor(255 * rgb). With the image y axis pointing down, flow to
the right (+u) is red, to the left (-u) cyan-blue, down (+v) yellow and up
(-v) violet.
"""

import numpy as np

from pwoc3d_keras.constants import UNKNOWN_FLOW_THRESHOLD
from pwoc3d_keras.visualization import _checks


# (number of steps, start RGB, index of the channel that ramps, ramp direction)
_WHEEL_SEGMENTS = (
    (15, (255, 0, 0), 1, +1),  # red -> yellow: green rises
    (6, (255, 255, 0), 0, -1),  # yellow -> green: red falls
    (4, (0, 255, 0), 2, +1),  # green -> cyan: blue rises
    (11, (0, 255, 255), 1, -1),  # cyan -> blue: green falls
    (13, (0, 0, 255), 0, +1),  # blue -> magenta: red rises
    (6, (255, 0, 255), 2, -1),  # magenta -> red: blue falls
)


def color_wheel():
    """Return the 55 wheel colours, float64 `(55, 3)` RGB in [0, 255]."""
    rows = []
    for steps, start, channel, direction in _WHEEL_SEGMENTS:
        ramp = np.floor(255 * np.arange(steps) / steps)
        colors = np.tile(np.asarray(start, dtype=np.float64), (steps, 1))
        colors[:, channel] = ramp if direction > 0 else 255 - ramp
        rows.append(colors)
    return np.concatenate(rows)


def known_flow(flow):
    """Boolean `(height, width)`: finite flow with |u| and |v| <= 1e9."""
    with np.errstate(invalid="ignore"):
        return np.all(np.isfinite(flow) & (np.abs(flow) <= UNKNOWN_FLOW_THRESHOLD), axis=-1)


def flow_to_color(flow, max_flow=None):
    """Colour-code optical flow `(height, width, 2)` (u, v) in pixels.

    `max_flow` (> 0) is the magnitude drawn at full saturation; by default
    the largest magnitude among the known pixels (1 if all are still, so a
    still field is white rather than a division by zero). Unknown pixels
    (NaN, or |u| or |v| > 1e9) are black. Returns uint8 RGB
    `(height, width, 3)`.
    """
    flow = _checks.field(flow, "flow", channels=2)
    max_flow = _checks.positive_scale(max_flow, "max_flow")
    known = known_flow(flow)
    u = np.where(known, flow[..., 0], 0.0)
    v = np.where(known, flow[..., 1], 0.0)
    radius = np.hypot(u, v)
    if max_flow is None:
        max_flow = float(radius.max()) if radius.max() > 0 else 1.0
    rgb = _wheel_color(u, v, radius / max_flow)
    return np.where(known[..., None], rgb, 0).astype(np.uint8)


def _wheel_color(u, v, radius):
    """Wheel colour of direction (u, v) at normalised `radius`; float RGB bytes."""
    wheel = color_wheel() / 255.0
    count = len(wheel)
    position = (np.arctan2(-v, -u) / np.pi + 1) / 2 * (count - 1)
    k0 = np.floor(position).astype(np.int64)
    k1 = (k0 + 1) % count
    fraction = (position - k0)[..., None]
    color = (1 - fraction) * wheel[k0] + fraction * wheel[k1]
    radius = radius[..., None]
    color = np.where(radius <= 1, 1 - radius * (1 - color), 0.75 * color)
    return np.floor(255 * color)
