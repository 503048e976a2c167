"""Keras metrics of scene flow (KITTI 2015 style), averaged over valid pixels.

`y_true` is the training target of `contract.py` (batch, height, width, 9):
ground truth u, v, d0, d1 in pixels, the validity of each, the foreground.
`y_pred` is the `PRED_SCENE_FLOW` output (batch, height, width, 4) in pixels, at
the ground truth's size. The components (D1, D2, Fl, SF), their validity and
the KITTI outlier rule are those of `pwoc3d_keras.evaluation.kitti`. Each
metric keeps the sum of its per-pixel values and the number of pixels across
batches (the KITTI devkit's pooling over all pixels of all frames), so
`result()` is sum / count; it is 0 while no pixel was valid.
"""

import keras
from keras import ops

from pwoc3d_keras.constants import KITTI_COMPONENTS
from pwoc3d_keras.contract import TARGET_CHANNELS, unpack_target
from pwoc3d_keras.evaluation.kitti import component_errors, outliers

REGIONS = ("all", "bg", "fg")


def _region_mask(y_true, region):
    foreground = ops.cast(unpack_target(y_true).foreground > 0.5, y_true.dtype)
    if region == "fg":
        return foreground
    if region == "bg":
        return 1.0 - foreground
    return ops.ones_like(foreground)


def _check_shapes(y_true, y_pred, metric_name):
    if y_true.shape[-1] != TARGET_CHANNELS or y_pred.shape[-1] != 4:
        raise ValueError(
            f"{metric_name}: expected y_true (batch, height, width, {TARGET_CHANNELS}) and y_pred "
            f"(batch, height, width, 4); got {tuple(y_true.shape)} and {tuple(y_pred.shape)}"
        )
    sizes = tuple(y_true.shape[1:3]), tuple(y_pred.shape[1:3])
    # Unknown sizes (TF graphs) cannot be compared here.
    if None not in (*sizes[0], *sizes[1]) and sizes[0] != sizes[1]:
        raise ValueError(
            f"{metric_name}: the prediction must have the ground truth's size; got y_true shape "
            f"{tuple(y_true.shape)} and y_pred shape {tuple(y_pred.shape)} (resize the prediction first)"
        )


class _ValidPixelMean(keras.metrics.Metric):
    """Mean of a per-pixel value over the valid pixels of a region, pooled across batches.

    Subclasses define `_per_pixel(errors) -> (batch, height, width)` from the
    output of `kitti.component_errors` for `self.component`. An optional `sample_weight` of
    shape (batch,) weights every pixel of its sample.
    """

    prefix = None

    def __init__(self, component, region="all", name=None, dtype=None):
        if component not in KITTI_COMPONENTS:
            raise ValueError(f"unknown component {component!r}; choose one of {KITTI_COMPONENTS}")
        if region not in REGIONS:
            raise ValueError(f"unknown region {region!r}; choose one of {REGIONS}")
        if name is None:
            name = f"{self.prefix}_{component.lower()}" + ("" if region == "all" else f"_{region}")
        super().__init__(name=name, dtype=dtype)
        self.component = component
        self.region = region
        self.total = self.add_weight(shape=(), initializer="zeros", name="total")
        self.count = self.add_weight(shape=(), initializer="zeros", name="count")

    def update_state(self, y_true, y_pred, sample_weight=None):
        y_true = ops.convert_to_tensor(y_true, self.dtype)
        y_pred = ops.convert_to_tensor(y_pred, self.dtype)
        _check_shapes(y_true, y_pred, self.name)
        target = unpack_target(y_true)
        errors = component_errors(target.scene_flow, target.valid, y_pred, ops)
        weight = ops.cast(errors[self.component][2], self.dtype) * _region_mask(y_true, self.region)
        if sample_weight is not None:
            weight = weight * ops.reshape(ops.convert_to_tensor(sample_weight, self.dtype), (-1, 1, 1))
        self.total.assign_add(ops.sum(self._per_pixel(errors) * weight))
        self.count.assign_add(ops.sum(weight))

    def result(self):
        return ops.divide_no_nan(self.total, self.count)

    def get_config(self):
        return {**super().get_config(), "component": self.component, "region": self.region}


@keras.saving.register_keras_serializable(package="pwoc3d")
class EndPointError(_ValidPixelMean):
    """Mean end-point error in pixels of one component (see the module docstring).

    Default name "epe_<component>" (lower case), with "_bg" / "_fg" for those regions.
    """

    prefix = "epe"

    def _per_pixel(self, errors):
        return errors[self.component][0]


@keras.saving.register_keras_serializable(package="pwoc3d")
class OutlierRate(_ValidPixelMean):
    """Percentage of valid pixels of a region that are KITTI outliers of one component.

    region "all", "bg" (foreground channel 0) or "fg" (foreground channel 1).
    Default name "outliers_<component>" (lower case), with "_bg" / "_fg" for those regions.
    """

    prefix = "outliers"

    def _per_pixel(self, errors):
        return 100.0 * ops.cast(outliers(errors, self.component, ops), self.dtype)


def scene_flow_metrics(regions=("all",)):
    """The KITTI set for the `PRED_SCENE_FLOW` output.

    Returns [epe_d1, epe_d2, epe_fl, epe_sf] over all valid pixels, then
    [outliers_d1, outliers_d2, outliers_fl, outliers_sf] per region (names
    suffixed "_bg" / "_fg" for those regions), for
    `model.compile(metrics={PRED_SCENE_FLOW: scene_flow_metrics(...)})`.
    """
    end_point_errors = [EndPointError(c) for c in KITTI_COMPONENTS]
    return end_point_errors + [OutlierRate(c, region) for region in regions for c in KITTI_COMPONENTS]
