"""Keras metrics of scene flow (KITTI 2015 style), averaged over valid pixels.

`y_true` is the training target of `contract.py` (batch, height, width, 9):
ground truth u, v, d0, d1 in pixels, the validity of each, the foreground.
`y_pred` is the `PRED_SCENE_FLOW` output (batch, height, width, 4) in pixels, at
the ground truth's size. Components:

    D1: d0, error |d0_gt - d0|, valid where d0 is known
    D2: d1, error |d1_gt - d1|, valid where d1 is known
    Fl: optical flow, error ||(u, v)_gt - (u, v)||_2, valid where u and v are known
    SF: all four, error ||gt - prediction||_2 of the 4-vector, valid where all are

A pixel is an outlier of D1, D2 or Fl where its error is > 3 px and > 5 % of the
ground truth's magnitude (|d| for disparities, ||(u, v)|| for flow); of SF
where it is an outlier of any of the three. Each metric keeps the sum of its
per-pixel values and the number of pixels across batches (the KITTI devkit's
pooling over all pixels of all frames), so `result()` is sum / count; it is 0
while no pixel was valid.
"""

import keras
from keras import ops

from pwoc3d_keras.constants import KITTI_COMPONENTS, OUTLIER_FRACTION, OUTLIER_PIXELS
from pwoc3d_keras.contract import TARGET_CHANNELS, unpack_target

REGIONS = ("all", "bg", "fg")


def _norm(x):
    return ops.sqrt(ops.sum(ops.square(x), axis=-1))


def _errors(y_true, y_pred):
    """Per component: (error, ground-truth magnitude, validity), each (batch, height, width).

    SF carries no magnitude: its outliers are derived from the other three.
    """
    gt, valid, _ = unpack_target(y_true)
    return {
        "D1": (ops.abs(gt[..., 2] - y_pred[..., 2]), ops.abs(gt[..., 2]), valid[..., 2]),
        "D2": (ops.abs(gt[..., 3] - y_pred[..., 3]), ops.abs(gt[..., 3]), valid[..., 3]),
        "Fl": (_norm(gt[..., 0:2] - y_pred[..., 0:2]), _norm(gt[..., 0:2]), valid[..., 0] * valid[..., 1]),
        "SF": (_norm(gt - y_pred), None, ops.prod(valid, axis=-1)),
    }


def _outlier(error, magnitude):
    flagged = ops.logical_and(error > OUTLIER_PIXELS, error > OUTLIER_FRACTION * magnitude)
    return ops.cast(flagged, error.dtype)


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
    output of `_errors` for `self.component`. An optional `sample_weight` of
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
        errors = _errors(y_true, y_pred)
        weight = errors[self.component][2] * _region_mask(y_true, self.region)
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
        if self.component == "SF":
            flags = [_outlier(*errors[c][0:2]) for c in ("D1", "D2", "Fl")]
            return 100.0 * ops.maximum(ops.maximum(flags[0], flags[1]), flags[2])
        return 100.0 * _outlier(*errors[self.component][0:2])


def scene_flow_metrics(regions=("all",)):
    """The KITTI set for the `PRED_SCENE_FLOW` output.

    Returns [epe_d1, epe_d2, epe_fl, epe_sf] over all valid pixels, then
    [outliers_d1, outliers_d2, outliers_fl, outliers_sf] per region (names
    suffixed "_bg" / "_fg" for those regions), for
    `model.compile(metrics={PRED_SCENE_FLOW: scene_flow_metrics(...)})`.
    """
    end_point_errors = [EndPointError(c) for c in KITTI_COMPONENTS]
    return end_point_errors + [OutlierRate(c, region) for region in regions for c in KITTI_COMPONENTS]
