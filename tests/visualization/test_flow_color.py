"""Flow colours against values derived by hand from the Middlebury wheel definition.

Wheel: RY 15, YG 6, GC 4, CB 11, BM 13, MR 6 (indices 0-14, 15-20, 21-24,
25-35, 36-48, 49-54), each ramp floor(255 * i / n). Position
k = (atan2(-v, -u) / pi + 1) / 2 * 54.
"""

import numpy as np
import pytest

from pwoc3d_keras.visualization.flow_color import color_wheel, flow_to_color


def _color(u, v, max_flow=1.0):
    return tuple(int(c) for c in flow_to_color(np.array([[[u, v]]]), max_flow=max_flow)[0, 0])


def test_wheel_has_55_colours_starting_red():
    wheel = color_wheel()
    assert wheel.shape == (55, 3)
    assert tuple(wheel[0]) == (255, 0, 0)
    assert tuple(wheel[15]) == (255, 255, 0)  # start of YG: yellow


@pytest.mark.parametrize(
    "u, v, expected",
    [
        # atan2(-0, -1) = -pi -> k = 0: red. Flow to the right is red.
        (1.0, 0.0, (255, 0, 0)),
        # atan2(-0, 1) = 0 -> k = 27 = CB step 2: (0, 255 - floor(510 / 11), 255).
        (-1.0, 0.0, (0, 209, 255)),
        # atan2(-1, -0) = -pi/2 -> k = 13.5: RY steps 13, 14 -> green (221 + 238) / 2.
        (0.0, 1.0, (255, 229, 0)),
        # atan2(1, -0) = pi/2 -> k = 40.5: BM steps 4, 5 -> red (78 + 98) / 2.
        (0.0, -1.0, (88, 0, 255)),
        # atan2(-s, -s) = -3pi/4 -> k = 6.75: RY 6, 7 -> green 0.25 * 102 + 0.75 * 119.
        (np.sqrt(0.5), np.sqrt(0.5), (255, 114, 0)),
    ],
)
def test_unit_vectors_take_wheel_colours(u, v, expected):
    assert _color(u, v) == expected


def test_radius_desaturates_towards_white_and_darkens_beyond_scale():
    assert _color(0.0, 0.0) == (255, 255, 255)
    # r = 0.5: 1 - 0.5 * (1 - c) -> floor(127.5) on the zero channels.
    assert _color(0.5, 0.0) == (255, 127, 127)
    # r = 2 > 1: 0.75 * c -> floor(191.25).
    assert _color(2.0, 0.0) == (191, 0, 0)


def test_default_scale_is_largest_known_magnitude_and_unknown_is_black():
    flow = np.array([[[2.0, 0.0], [1.0, 0.0], [1e10, 0.0], [np.nan, 0.0]]])
    colors = flow_to_color(flow)
    assert colors.dtype == np.uint8 and colors.shape == (1, 4, 3)
    assert tuple(colors[0, 0]) == (255, 0, 0)
    assert tuple(colors[0, 1]) == (255, 127, 127)
    assert not colors[0, 2:].any()


def test_still_field_is_white():
    assert np.all(flow_to_color(np.zeros((2, 3, 2))) == 255)


@pytest.mark.parametrize("shape", [(4, 4), (4, 4, 3), (0, 4, 2)])
def test_bad_shape_names_it(shape):
    with pytest.raises(ValueError, match=r"\(height, width, 2\)"):
        flow_to_color(np.zeros(shape))


@pytest.mark.parametrize("max_flow", [0.0, -1.0, np.nan])
def test_bad_scale_names_it(max_flow):
    with pytest.raises(ValueError, match="max_flow"):
        flow_to_color(np.zeros((2, 2, 2)), max_flow=max_flow)
