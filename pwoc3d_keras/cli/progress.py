"""A progress bar that needs no Keras, for `pwoc3d predict`.

The other commands show `keras.utils.Progbar`; `pwoc3d predict` of an ONNX
file runs without Keras, whose import alone takes longer than such a command's
frame, so it shows this one. It draws the same line, "3/10 [=====>.....] - 4s
1.2s/sample", redrawn in place on a terminal and printed once at the end
otherwise (a log file gets one line, not one per update).
"""

import sys
import time

BAR_WIDTH = 30


class Progress:
    """`Progress(total, unit).add(n)` after each n finished items; the last add ends the line."""

    def __init__(self, total, unit, stream=None):
        self.total, self.unit, self.done = total, unit, 0
        self.stream = sys.stdout if stream is None else stream
        self.interactive = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.monotonic()

    def add(self, count):
        self.done += count
        finished = self.done >= self.total
        if self.interactive or finished:
            self.stream.write(("\r" if self.interactive else "") + self.line() + ("\n" if finished else ""))
            self.stream.flush()

    def line(self):
        """The bar as it stands: done/total, the bar, seconds so far (or left) and per item."""
        elapsed = time.monotonic() - self.start
        filled = BAR_WIDTH * self.done // max(self.total, 1)
        bar = "=" * filled + (">" if filled < BAR_WIDTH else "") + "." * max(BAR_WIDTH - filled - 1, 0)
        per_item = elapsed / self.done if self.done else 0.0
        if self.done < self.total:
            timing = f"ETA: {per_item * (self.total - self.done):.0f}s"
        else:
            timing = f"{elapsed:.0f}s"
        return f"{self.done}/{self.total} [{bar}] - {timing} {per_item:.1f}s/{self.unit}"
