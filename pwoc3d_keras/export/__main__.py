"""`python -m pwoc3d_keras.export`: the TensorFlow child of a JAX or PyTorch export."""

import sys

from pwoc3d_keras.export.tensorflow_process import main

sys.exit(main())
