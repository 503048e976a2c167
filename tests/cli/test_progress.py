"""Tests of `pwoc3d_keras/cli/progress.py`: one line in a log, a bar redrawn in place on a terminal."""

import io

from pwoc3d_keras.cli.progress import BAR_WIDTH, Progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_log_gets_the_finished_line_only():
    stream = io.StringIO()
    progress = Progress(3, "sample", stream=stream)
    progress.add(1)
    progress.add(1)
    assert stream.getvalue() == ""
    progress.add(1)
    (line,) = stream.getvalue().splitlines()
    assert line.startswith(f"3/3 [{'=' * BAR_WIDTH}] - ") and line.endswith("s/sample")


def test_a_terminal_sees_each_step_redrawn_in_place():
    stream = _Terminal()
    progress = Progress(4, "sample", stream=stream)
    progress.add(1)
    progress.add(3)
    first, last = stream.getvalue().split("\r")[1:]
    assert first.startswith(f"1/4 [{'=' * (BAR_WIDTH // 4)}>{'.' * (BAR_WIDTH - BAR_WIDTH // 4 - 1)}] - ETA: ")
    assert last.startswith("4/4 [") and last.endswith("s/sample\n")
