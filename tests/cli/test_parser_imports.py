"""Building the `pwoc3d` parser, and `--help`, import neither Keras nor a backend."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]
HEAVY = ("keras", "tensorflow", "jax", "torch")

# Runs in a fresh interpreter: this test process has imported Keras already.
_PROBE = """
import json, sys
from pwoc3d_keras.cli import build_parser, main
build_parser()
for argv in %r:
    try:
        main(argv)
    except SystemExit:
        pass
print(json.dumps(sorted(m for m in %r if m in sys.modules)))
"""


@pytest.mark.parametrize("argv", [[], ["--help"], ["train", "--help"], ["evaluate", "--help"]])
def test_parser_and_help_import_no_keras_or_backend(argv):
    code = _PROBE % ([argv] if argv else [], HEAVY)
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, env=dict(os.environ),
                            capture_output=True, timeout=120, text=True)
    assert result.returncode == 0, result.stderr
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert loaded == [], f"building the parser for {argv} imported {loaded}"
