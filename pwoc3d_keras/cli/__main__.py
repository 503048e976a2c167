"""`python -m pwoc3d_keras.cli`, the same as the `pwoc3d` command."""

import sys

from pwoc3d_keras.cli import main

sys.exit(main())
