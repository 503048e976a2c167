"""Keep TensorFlow's C++ start-up lines off the `pwoc3d` command's stderr.

TF_CPP_MIN_LOG_LEVEL=2 hides TensorFlow's C++ INFO and WARNING lines, except
those it logs through absl while its shared libraries load, before it reads
the variable (TensorFlow >= 2.19): "oneDNN custom operations are on ...", once
per library, each after absl's "WARNING: All log messages before
absl::InitializeLog() is called are written to STDERR". No setting reaches
them, so `hide_start_up_lines` points file descriptor 2 at a temporary file
for the duration of `import tensorflow`, wherever that import happens, and
writes every other captured line back.
"""

import contextlib
import importlib.abc
import importlib.util
import os
import sys
import tempfile

START_UP_MARKERS = (
    b"All log messages before absl::InitializeLog() is called",
    b"] oneDNN custom operations are on",
)


@contextlib.contextmanager
def _start_up_lines_dropped():
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            # Back to descriptor 2, where the C++ lines were headed.
            with open(os.dup(2), "wb") as stderr:
                stderr.writelines(
                    line for line in capture if not any(marker in line for marker in START_UP_MARKERS)
                )


class _QuietLoader(importlib.abc.Loader):
    """Runs TensorFlow's own loader inside the capture, then leaves the import system as it was."""

    def __init__(self, loader, finder):
        self._loader, self._finder = loader, finder

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        # TensorFlow sees its own loader, as in a plain import.
        module.__spec__.loader = module.__loader__ = self._loader
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self._finder)
        with _start_up_lines_dropped():
            self._loader.exec_module(module)


class _TensorFlowFinder(importlib.abc.MetaPathFinder):
    """Finds `tensorflow` with the other finders and wraps its loader.

    It stays installed until TensorFlow is imported: Keras and PyTorch probe
    for it with `importlib.util.find_spec` long before (or without) importing it.
    """

    def __init__(self):
        self._finding = False

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "tensorflow" or self._finding:
            return None
        self._finding = True
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._finding = False
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader, self)
        return spec


def hide_start_up_lines():
    """Drop TensorFlow's start-up lines from stderr when it is imported later in this process."""
    if "tensorflow" not in sys.modules and not any(
        isinstance(finder, _TensorFlowFinder) for finder in sys.meta_path
    ):
        sys.meta_path.insert(0, _TensorFlowFinder())
