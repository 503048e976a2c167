import pathlib
import sys

# The helpers beside the tests (reference fixture, checkpoint writer).
sys.path.insert(0, str(pathlib.Path(__file__).parent))
