"""A small line plot drawn with OpenCV, for benchmark figures (no plotting library needed)."""

import cv2
import numpy as np

from pwoc3d_keras.visualization.saving import write_png

# RGB, as the image is drawn and written.
COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (127, 127, 127))
WIDTH, HEIGHT = 720, 480
LEFT, RIGHT, TOP, BOTTOM = 70, 200, 40, 60


def _ticks(low, high, count=5):
    step = (high - low) / count
    magnitude = 10 ** np.floor(np.log10(step))
    step = min((m * magnitude for m in (1, 2, 2.5, 5, 10) if m * magnitude >= step), default=step)
    return np.arange(np.ceil(low / step) * step, high + 1e-9, step)


def save_line_plot(path, series, x_label, y_label, title, references=None):
    """Write a PNG of `series` {name: (xs, ys)} as lines with markers, and `references` {name: y} as dashes.

    The legend sits right of the axes; the PNG is written atomically. Returns `path`.
    """
    references = references or {}
    xs = np.concatenate([np.asarray(x, float) for x, _ in series.values()])
    ys = np.concatenate([np.asarray(y, float) for _, y in series.values()] + [np.asarray(list(references.values()))])
    x_low, x_high = 0.0, float(xs.max()) * 1.05
    y_low, y_high = 0.0, float(np.nanmax(ys)) * 1.1
    image = np.full((HEIGHT, WIDTH, 3), 255, np.uint8)

    def point(x, y):
        px = LEFT + (x - x_low) / (x_high - x_low) * (WIDTH - LEFT - RIGHT)
        py = HEIGHT - BOTTOM - (y - y_low) / (y_high - y_low) * (HEIGHT - TOP - BOTTOM)
        return int(round(px)), int(round(py))

    font, black, grey = cv2.FONT_HERSHEY_SIMPLEX, (0, 0, 0), (200, 200, 200)
    for y in _ticks(y_low, y_high):
        cv2.line(image, point(x_low, y), point(x_high, y), grey, 1)
        cv2.putText(image, f"{y:g}", (8, point(0, y)[1] + 5), font, 0.45, black, 1, cv2.LINE_AA)
    for x in _ticks(x_low, x_high):
        cv2.line(image, point(x, y_low), point(x, y_low + (y_high - y_low) * 0.01), black, 1)
        cv2.putText(image, f"{x:g}", (point(x, 0)[0] - 10, HEIGHT - BOTTOM + 20), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.rectangle(image, point(x_low, y_high), point(x_high, y_low), black, 1)
    cv2.putText(image, title, (LEFT + 120, 22), font, 0.6, black, 1, cv2.LINE_AA)
    cv2.putText(image, x_label, (LEFT + 150, HEIGHT - 15), font, 0.5, black, 1, cv2.LINE_AA)
    cv2.putText(image, y_label, (8, TOP - 10), font, 0.45, black, 1, cv2.LINE_AA)
    legend = [(name, COLOURS[i % len(COLOURS)], False) for i, name in enumerate(series)]
    legend += [(name, COLOURS[(len(series) + i) % len(COLOURS)], True) for i, name in enumerate(references)]
    for (name, colour, dashed), row in zip(legend, range(len(legend))):
        if dashed:
            for start in np.arange(x_low, x_high, (x_high - x_low) / 60)[::2]:
                y = references[name]
                cv2.line(image, point(start, y), point(start + (x_high - x_low) / 60, y), colour, 2, cv2.LINE_AA)
        else:
            x, y = (np.asarray(v, float) for v in series[name])
            points = [point(a, b) for a, b in zip(x, y) if np.isfinite(b)]
            for a, b in zip(points, points[1:]):
                cv2.line(image, a, b, colour, 2, cv2.LINE_AA)
            for p in points:
                cv2.circle(image, p, 4, colour, -1, cv2.LINE_AA)
        y = TOP + 20 + 22 * row
        cv2.line(image, (WIDTH - RIGHT + 12, y - 4), (WIDTH - RIGHT + 36, y - 4), colour, 2, cv2.LINE_AA)
        cv2.putText(image, name, (WIDTH - RIGHT + 42, y), font, 0.42, black, 1, cv2.LINE_AA)
    return write_png(path, image)
