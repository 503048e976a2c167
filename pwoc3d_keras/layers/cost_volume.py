"""The cost volume (correlation) between left-t features and warped features."""

import contextlib
import contextvars
import itertools
import math

import keras
from keras import ops


def displacements(search_range, dimension):
    """The (dy, dx) offsets of a cost volume, in channel order.

    1D (stereo): the leftward shifts `dx = 0, -1, ..., -2r` (disparities are
    positive leftwards, so only one side is searched), `dy = 0`.
    2D (flow): `dy, dx` in `-r..r`, channel `(dy + r) * (2r + 1) + (dx + r)`.
    """
    if dimension == 1:
        return [(0, -i) for i in range(2 * search_range + 1)]
    if dimension == 2:
        span = range(-search_range, search_range + 1)
        return [(dy, dx) for dy in span for dx in span]
    raise ValueError(f"dimension must be 1 or 2, got {dimension!r}")


FORMS = ("stacked", "sliced")


def correlation(features, warped, offsets, form="stacked"):
    """Scaled dot products of `features` with shifted copies of `warped`.

        cv[b, y, x, k] = sum_c(features[b, y, x, c] * warped[b, y + dy_k, x + dx_k, c]) / sqrt(C)

    where C is the channel count and `warped` is zero outside the map. This is
    the normalisation of RAFT's correlation: for features of unit variance the
    costs are of order one, the scale of the features they are concatenated
    with in the scene flow estimator.

    The authors' code computes `mean_c(...) / K` instead (K = len(offsets);
    the paper divides by C only), which is this volume times 1 / (K sqrt(C)):
    between 1e-8 and 1e-5 for a freshly initialised network, 1,000 to 100,000
    times smaller than the features beside them, so training from scratch
    never learns to use the costs. The two differ by a constant factor, so
    the checkpoint loader folds 1 / (K sqrt(C)) into the estimators' first
    convolution (`authors_cost_volume_factor`) and the authors' weights give
    their numbers exactly.

    Two forms compute the same sums (equal but for rounding); which one is
    faster depends on the backend and on whether a gradient follows
    (`fastest_form`; `benchmarks/cost_volume.py` times both):

    - "stacked": the offsets of one row shift `dy` are gathered together
      (`shifted_groups`: one slice of the padded rows, one `take` of all the
      column shifts) and the channel sum is an `einsum`, a batched matrix
      product. A 2D volume is 9 such steps, a small graph; TensorFlow
      trains it faster than the sliced form, and XLA runs its forward pass
      faster. On TensorFlow its gradient is written out
      (`written_out_gradient`).
    - "sliced": one slice of the padded map per offset (`shifted_copies`),
      multiplied with `features` and summed over the channels, as the
      authors' code does. At the level-2 size its forward pass is 3 to 5
      times faster on TensorFlow and PyTorch, whose gather copies C values
      at a time; on TensorFlow the gradient of 81 slices (81 padded maps to
      add up) is slower than the gather's.

    Args:
        features, warped: (batch, height, width, channels).
        offsets: list of K (dy, dx) integer pairs; the output channels follow it.
        form: "stacked" or "sliced".

    Returns:
        (batch, height, width, K).
    """
    features, warped = ops.convert_to_tensor(features), ops.convert_to_tensor(warped)
    if form == "stacked":
        costs = (_stacked_with_gradient if written_out_gradient() else _stacked)(features, warped, offsets)
    elif form == "sliced":
        costs = [ops.sum(features * shifted, axis=-1, keepdims=True) for shifted in shifted_copies(warped, offsets)]
        costs = ops.concatenate(costs, axis=-1)
    else:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    return costs / math.sqrt(features.shape[-1])


def _stacked(features, warped, offsets, shifted=None):
    """The stacked form's channel sums (unscaled), from `shifted_groups(warped, offsets)` unless given."""
    if shifted is None:
        shifted = shifted_groups(warped, offsets)
    return ops.concatenate([ops.einsum("bhwc,bhwkc->bhwk", features, copies) for copies in shifted], axis=-1)


def _stacked_with_gradient(features, warped, offsets):
    """`_stacked`, with its gradient written out.

    With `g` the gradient of the (batch, height, width, K) sums and
    `(dy_k, dx_k)` the offsets,

        d features[b, y, x, c] = sum_k g[b, y, x, k] * warped[b, y + dy_k, x + dx_k, c]
        d warped[b, y, x, c]   = sum_k g[b, y - dy_k, x - dx_k, k] * features[b, y - dy_k, x - dx_k, c]

    (zero outside the map): two more stacked correlations, one with the
    forward pass's shifted copies, one with the features and `g` shifted
    by the negated offsets (`shifted_groups`, `shifted_costs`), so the
    gradient is gathers and batched matrix products like the forward pass.
    Left to automatic differentiation, the gradient of the forward pass's
    `take` is a scatter-add of every copy back into the padded map.
    """
    negated = [(-dy, -dx) for dy, dx in offsets]

    @ops.custom_gradient
    def channel_sums(features, warped):
        shifted = list(shifted_groups(warped, offsets))

        def gradient(*args, upstream=None):
            # TensorFlow and JAX pass the upstream gradient alone, PyTorch the inputs and `upstream=`.
            if upstream is None:
                (upstream,) = args
            # TensorFlow builds the gradient outside the layer's scope; this names its operations.
            with keras.name_scope("cost_volume_gradient"):
                upstream_back = shifted_costs(upstream, offsets)
                d_features = 0.0
                d_warped = 0.0
                first = 0
                for copies, features_back in zip(shifted, shifted_groups(features, negated)):
                    group = slice(first, first + ops.shape(copies)[3])
                    d_features = d_features + ops.einsum("bhwk,bhwkc->bhwc", upstream[..., group], copies)
                    d_warped = d_warped + ops.einsum("bhwk,bhwkc->bhwc", upstream_back[..., group], features_back)
                    first = group.stop
                return d_features, d_warped

        return _stacked(features, warped, offsets, shifted), gradient

    return channel_sums(features, warped)


def written_out_gradient():
    """Whether the stacked form differentiates through `_stacked_with_gradient`: on TensorFlow only.

    The synthetic recipe's training step (128x256, batch 1), interleaved
    against the backend's own differentiation of the same forward pass
    (`benchmarks/cost_volume_gradient.py`, a 2-core AMD EPYC): TensorFlow
    1.12-1.16 times as many steps a minute. PyTorch 0.90-0.98 times, its
    eager dispatch paying for the gradient's extra gathers. JAX 1.02-1.04
    times, but under Keras' JAX data parallelism (two host devices) three
    SGD steps parted from one device's by 3.4e-3 of a weight, against
    7.6e-7 with JAX's own gradient, although the volume alone gives one
    device's gradient under the same sharding; so JAX and PyTorch
    differentiate `_stacked` themselves.
    """
    return keras.backend.backend() == "tensorflow"


_FORM = contextvars.ContextVar("cost_volume_form", default=None)


@contextlib.contextmanager
def cost_volume_form(form):
    """Make every `CostVolume` called (or traced) inside compute in `form`, whatever `fastest_form` says.

    The ONNX export traces under `cost_volume_form("stacked")`: tf2onnx
    converted the sliced graph in 319 s against 112 s, and onnxruntime ran
    the two files at the same speed (a 375x1242 frame, median of 15: 1.64
    and 1.55 s).
    """
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    token = _FORM.set(form)
    try:
        yield
    finally:
        _FORM.reset(token)


def fastest_form(training):
    """The form of `correlation` that `CostVolume` uses: "sliced" for forward passes on TensorFlow and PyTorch.

    Measured on the whole network (375x1242 frame, CPU): TensorFlow's
    compiled frame is about 1.4x faster sliced; its training step (128x256)
    is about 1.4x slower, with a longer first trace, so training stays
    stacked. Under `jax.jit` the stacked forward pass is faster. Inside
    `cost_volume_form` its form wins.
    """
    asked = _FORM.get()
    if asked is not None:
        return asked
    if training or keras.backend.backend() == "jax":
        return "stacked"
    return "sliced"


def _padded(warped, offsets):
    """`warped` zero-padded so that every offset's window lies inside; with the pad above and left of it."""
    dys = [dy for dy, _ in offsets]
    dxs = [dx for _, dx in offsets]
    top, bottom = max(0, -min(dys)), max(0, max(dys))
    left, right = max(0, -min(dxs)), max(0, max(dxs))
    return ops.pad(warped, ((0, 0), (top, bottom), (left, right), (0, 0))), top, left


def shifted_groups(warped, offsets):
    """The shifted copies of `warped` that the stacked `correlation` compares with, one tensor per row shift.

    For each run of consecutive offsets with the same `dy` (in order), a
    (batch, height, width, shifts, channels) tensor holding
    `warped[b, y + dy, x + dx, c]` for the run's `dx`, zero outside the map:
    one slice of the padded rows, then one `take` of all the column shifts.
    """
    padded, top, left = _padded(warped, offsets)
    shape = ops.shape(warped)
    height, width = shape[1], shape[2]
    columns = ops.arange(width)[:, None]
    for dy, run in itertools.groupby(offsets, key=lambda offset: offset[0]):
        rows = padded[:, top + dy : top + dy + height]
        shifts = ops.convert_to_tensor([left + dx for _, dx in run])
        yield ops.take(rows, columns + shifts[None, :], axis=2)


def shifted_costs(costs, offsets):
    """Each cost moved to the pixel of `warped` it compared with.

    `costs` is (batch, height, width, K), its channels following `offsets`;
    the result, of the same shape, holds `costs[b, y - dy_k, x - dx_k, k]`,
    zero outside the map: one `take` from the zero-padded costs flattened
    per image.
    """
    padded, top, left = _padded(costs, [(-dy, -dx) for dy, dx in offsets])
    shape = ops.shape(costs)
    count = len(offsets)
    rows = ops.arange(shape[1])[:, None, None] + ops.convert_to_tensor([top - dy for dy, _ in offsets])
    columns = ops.arange(shape[2])[None, :, None] + ops.convert_to_tensor([left - dx for _, dx in offsets])
    # The flat index of (row y - dy_k, column x - dx_k, channel k) in one padded image.
    index = (rows * ops.shape(padded)[2] + columns) * count + ops.arange(count)
    return ops.take(ops.reshape(padded, (shape[0], -1)), index, axis=1)


def shifted_copies(warped, offsets):
    """The shifted copies of `warped` that the sliced `correlation` compares with, one per offset.

    For each offset, (batch, height, width, channels) holding
    `warped[b, y + dy, x + dx, c]`, zero outside the map: a slice of the
    padded map.
    """
    padded, top, left = _padded(warped, offsets)
    shape = ops.shape(warped)
    height, width = shape[1], shape[2]
    for dy, dx in offsets:
        yield padded[:, top + dy : top + dy + height, left + dx : left + dx + width]


def authors_cost_volume_factor(channels, offsets):
    """The authors' cost volume divided by `correlation`'s: 1 / (K sqrt(C)).

    Their `mean_c(...) / K` is `sum_c(...) / (C K)`; ours is `sum_c(...) / sqrt(C)`.
    """
    return 1.0 / (len(offsets) * math.sqrt(channels))


@keras.saving.register_keras_serializable(package="pwoc3d")
class CostVolume(keras.layers.Layer):
    """Cost volume of PWOC-3D: 1D for stereo (2r + 1 channels), 2D for flow ((2r + 1)^2).

    Inputs: `[features, warped]`, both (batch, height, width, channels).
    Output: (batch, height, width, 2r + 1) or (batch, height, width, (2r + 1)**2),
    float32. See `correlation` for the maths and its two forms; a call
    computes the one `fastest_form(training)` names.

    Float32 under every network dtype policy (unless `dtype` is given): each
    cost is a sum of C products that largely cancel, and bfloat16 keeps 8
    significant bits of it.
    """

    def __init__(self, search_range=4, dimension=2, **kwargs):
        super().__init__(**{"dtype": "float32", **kwargs})
        self.search_range = int(search_range)
        self.dimension = int(dimension)
        self.offsets = displacements(self.search_range, self.dimension)

    def call(self, inputs, training=None):
        features, warped = inputs
        return correlation(features, warped, self.offsets, form=fastest_form(training))

    def compute_output_shape(self, input_shape):
        return tuple(input_shape[0][:3]) + (len(self.offsets),)

    def get_config(self):
        return {
            **super().get_config(),
            "search_range": self.search_range,
            "dimension": self.dimension,
        }
