"""The one object that describes a PWOC-3D variant."""

import dataclasses
import math

from pwoc3d_keras.constants import MEAN_PIXELS, PRECISIONS, VARIANTS

# The narrowest convolutions (16 channels at width 1) keep two channels: only
# the outputs have one, which is how a weights file shows its variant
# (`loading.weights_file_config`).
MIN_WIDTH = 0.125


@dataclasses.dataclass(frozen=True)
class PWOC3DConfig:
    """A PWOC-3D variant.

    Attributes:
        variant: "basic" (no feature pyramid top-down path, no occlusion
            estimation), "fpn" (feature pyramid, no occlusion) or "full"
            (feature pyramid and occlusion estimation, the paper's model).
        search_range: cost-volume search radius r (1D: 2r + 1 shifts, 2D:
            (2r + 1)^2 offsets). The authors' weights use 4.
        mean_pixel: RGB mean subtracted from the inputs; loading a checkpoint
            overwrites it with the checkpoint's value.
        rescale_output: see `layers.Postprocessing`; False reproduces the
            authors' output exactly.
        dtype_policy: the Keras dtype policy of the convolutions, "float32",
            "mixed_bfloat16" or "mixed_float16" (see docs/precision.md), or
            None for Keras' global policy when the model is built.
        width: factor on the channels of every hidden convolution (the
            paper's widths times `width`, rounded; at least `MIN_WIDTH`); the outputs
            (4 scene-flow channels, 1 per mask) keep theirs. The paper's
            network and the authors' weights have width 1.0, and their
            checkpoints are refused by a model of another width. Smaller
            widths give small networks of the same structure, for tests and
            quick experiments: 0.25 has about a tenth of the weights.
    """

    variant: str = "full"
    search_range: int = 4
    mean_pixel: tuple = MEAN_PIXELS["kitti"]
    rescale_output: bool = False
    dtype_policy: str | None = None
    width: float = 1.0

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.search_range < 1:
            raise ValueError(f"search_range must be >= 1, got {self.search_range!r}")
        object.__setattr__(self, "mean_pixel", tuple(float(m) for m in self.mean_pixel))
        if len(self.mean_pixel) != 3:
            raise ValueError(f"mean_pixel must have 3 values (RGB), got {self.mean_pixel!r}")
        if not (math.isfinite(self.width) and self.width >= MIN_WIDTH):
            raise ValueError(f"width must be a finite number >= {MIN_WIDTH}, got {self.width!r}")
        object.__setattr__(self, "width", float(self.width))
        policies = tuple(PRECISIONS.values())
        if self.dtype_policy is not None and self.dtype_policy not in policies:
            raise ValueError(f"dtype_policy must be one of {policies} or None, got {self.dtype_policy!r}")

    @property
    def feature_pyramid(self):
        return self.variant in ("fpn", "full")

    @property
    def occlusion(self):
        return self.variant == "full"

    def to_dict(self):
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values):
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown PWOC3DConfig fields: {sorted(unknown)}")
        return cls(**values)
