"""Small PWOC-3D networks for the tests whose point is not the full size.

The same structure as the paper's network at a quarter of its channels
(`PWOC3DConfig.width`): about a tenth of the weights, so building, calling
and training it is several times cheaper. Parity with the authors' outputs,
their checkpoints and export parity keep the full widths.
"""

from pwoc3d_keras.models import PWOC3D, PWOC3DConfig

SMALL_WIDTH = 0.25


def small_config(variant="full", **fields):
    """The `PWOC3DConfig` of `variant` at `SMALL_WIDTH` (or the `width` in `fields`), with other `fields` as given."""
    return PWOC3DConfig(**{"variant": variant, "width": SMALL_WIDTH, **fields})


def small_model(variant="full", **fields):
    """A new small PWOC-3D of `variant` (`small_config`)."""
    return PWOC3D(small_config(variant, **fields))
