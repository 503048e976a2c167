"""Load the authors' TensorFlow 2 checkpoints into our model.

The authors' weights are TF2 object-based checkpoints (`name.index` +
`name.data-00000-of-00001`) written by legacy tf.keras `save_weights`. Their
keys name each sub-model and count its layers with weights in creation order:

    feature_pyramid_network/layer_with_weights-K/{kernel,bias}/.ATTRIBUTES/VARIABLE_VALUE
    sceneflow_estimators/I/layer_with_weights-K/...   (I = 0..4 for levels 6..2)
    occlusion_estimators/I/layer_with_weights-K/...
    context_network/layer_with_weights-K/...
    mean_pixel/.ATTRIBUTES/VARIABLE_VALUE

`tf.train.load_checkpoint` reads them without any model code; the tables
below give, for each sub-model, our layer names in the authors' order.

One array is stored differently: our cost volumes are the authors' times
K sqrt(C) (see `layers.cost_volume.correlation`), so the cost-volume input
rows of each scene flow estimator's first kernel are the authors' times
1 / (K sqrt(C)). `assign_checkpoint` and `checkpoint_tensors` convert, and the
network computes exactly what the authors' does.
"""

import collections
import os

import keras
import numpy as np

from pwoc3d_keras.constants import PYRAMID_LEVELS
from pwoc3d_keras.errors import CheckpointError
from pwoc3d_keras.layers.cost_volume import authors_cost_volume_factor
from pwoc3d_keras.models.context_network import LAYERS as CONTEXT_LAYERS
from pwoc3d_keras.models.feature_pyramid import ENCODER
from pwoc3d_keras.models.pwoc3d import WARPED

# The one data shard of the checkpoints the authors wrote, beside `prefix.index`.
CHECKPOINT_DATA_SUFFIX = ".data-00000-of-00001"

FEATURE_PYRAMID_ORDER = [name for name, _, _ in ENCODER] + ["pyramid_top"] + [
    name
    for level in (5, 4, 3, 2)
    for name in (f"upsample_{level + 1}_to_{level}", f"refine_{level}")
]
SCENE_FLOW_ORDER = [
    "conv1", "conv2", "conv3", "conv4", "conv_features", "conv_estimate",
    "upsample_estimate", "upsample_features",
]
OCCLUSION_ORDER = [
    "conv1", "conv2", "conv3", "conv4", "conv_features", "conv_mask",
    "upsample_features", "upsample_mask",
]
CONTEXT_ORDER = [f"conv{index}" for index in range(1, len(CONTEXT_LAYERS) + 2)]
MEAN_PIXEL_KEY = "mean_pixel/.ATTRIBUTES/VARIABLE_VALUE"
OCCLUSION_PREFIX = "occlusion_estimators/"


def _is_bookkeeping(key):
    """Keys that hold no model weight: the object graph, optimizer state, counters."""
    return (
        key == "_CHECKPOINTABLE_OBJECT_GRAPH"
        or ".OPTIMIZER_SLOT" in key
        or key.startswith(("optimizer/", "save_counter/", "epoch/", "best_sf_koe/"))
    )


def _variable_key(prefix, index, attribute):
    return f"{prefix}/layer_with_weights-{index}/{attribute}/.ATTRIBUTES/VARIABLE_VALUE"


def _submodel_variables(prefix, submodel, order):
    variables = {}
    present = {layer.name for layer in submodel.layers}
    for index, layer_name in enumerate(name for name in order if name in present):
        layer = submodel.get_layer(layer_name)
        variables[_variable_key(prefix, index, "kernel")] = layer.kernel
        variables[_variable_key(prefix, index, "bias")] = layer.bias
    return variables


def checkpoint_variables(model):
    """Map every key of an authors' checkpoint to the variable of `model` it fills."""
    variables = {MEAN_PIXEL_KEY: model.get_layer("preprocessing").mean_pixel}
    variables.update(
        _submodel_variables(
            "feature_pyramid_network",
            model.get_layer("feature_pyramid_network"),
            FEATURE_PYRAMID_ORDER,
        )
    )
    for index, level in enumerate(PYRAMID_LEVELS):
        variables.update(
            _submodel_variables(
                f"sceneflow_estimators/{index}",
                model.get_layer(f"scene_flow_estimator_{level}"),
                SCENE_FLOW_ORDER,
            )
        )
        if model.pwoc3d_config.occlusion:
            variables.update(
                _submodel_variables(
                    f"occlusion_estimators/{index}",
                    model.get_layer(f"occlusion_estimator_{level}"),
                    OCCLUSION_ORDER,
                )
            )
    variables.update(
        _submodel_variables("context_network", model.get_layer("context_network"), CONTEXT_ORDER)
    )
    return variables


def _cost_volume_factors(model):
    """{estimator first-kernel key: (input channels,) authors' cost volume / ours}.

    1 / (K sqrt(C)) on the channels each cost volume feeds, 1 on the rest
    (features and up-sampled estimates, stored as the authors store them).
    """
    factors = {}
    for index, level in enumerate(PYRAMID_LEVELS):
        key = _variable_key(f"sceneflow_estimators/{index}", 0, "kernel")
        kernel = model.get_layer(f"scene_flow_estimator_{level}").get_layer(SCENE_FLOW_ORDER[0]).kernel
        column = np.ones(kernel.shape[2], dtype=np.float64)
        start = 0
        for image_key, _ in WARPED:
            volume = model.get_layer(f"cost_volume_{image_key}_{level}")
            channels = volume.input[0].shape[-1]
            column[start : start + len(volume.offsets)] = authors_cost_volume_factor(channels, volume.offsets)
            start += len(volume.offsets)
        factors[key] = column[None, None, :, None]
    return factors


def checkpoint_tensors(model):
    """`model`'s weights as the authors' checkpoint holds them: key -> NumPy array."""
    factors = _cost_volume_factors(model)
    tensors = {}
    for key, variable in checkpoint_variables(model).items():
        value = keras.ops.convert_to_numpy(variable).astype(np.float64)
        tensors[key] = (value / factors[key] if key in factors else value).astype(np.float32)
    return tensors


def resolve_checkpoint(path):
    """The checkpoint prefix for `path`: a prefix, its `.index` file, or a folder."""
    path = os.fspath(path)
    if os.path.isdir(path):
        import tensorflow as tf

        prefix = tf.train.latest_checkpoint(path)
        if prefix is None:
            raise CheckpointError(f"no TensorFlow checkpoint found in folder {path}")
        return prefix
    for suffix in (".index", CHECKPOINT_DATA_SUFFIX):
        if path.endswith(suffix):
            return path[: -len(suffix)]
    return path


def read_checkpoint(path):
    """Read an authors' checkpoint into a dict key -> NumPy array (weights only)."""
    # TensorFlow only here and in `resolve_checkpoint`: importing the model
    # under JAX or PyTorch must not load it.
    import tensorflow as tf

    prefix = resolve_checkpoint(path)
    if not os.path.exists(prefix + ".index"):
        raise CheckpointError(f"checkpoint index not found: {prefix}.index")
    try:
        reader = tf.train.load_checkpoint(prefix)
    except (tf.errors.OpError, ValueError) as error:
        raise CheckpointError(f"cannot read TensorFlow checkpoint {prefix}: {error}") from error
    tensors = {}
    for key in reader.get_variable_to_shape_map():
        if _is_bookkeeping(key):
            continue
        try:
            tensors[key] = reader.get_tensor(key)
        # A truncated or damaged .data file fails as an OpError (DataLossError on a
        # checksum), an IndexError ("Read less bytes than requested") or others.
        except Exception as error:  # noqa: BLE001 - the reader's failures have no common type
            reason = str(error).splitlines()[0] if str(error) else ""
            raise CheckpointError(
                f"cannot read TensorFlow checkpoint {prefix}: {prefix}{CHECKPOINT_DATA_SUFFIX} is truncated or "
                f"damaged (reading {key}: {type(error).__name__}: {reason})"
            ) from error
    return tensors


def checkpoint_variant(tensors):
    """"full" if the checkpoint holds occlusion estimators, else "fpn"."""
    return "full" if any(key.startswith(OCCLUSION_PREFIX) for key in tensors) else "fpn"


def assign_checkpoint(model, tensors, source="checkpoint"):
    """Assign checkpoint `tensors` to `model`, after checking they match exactly.

    Raises CheckpointError naming every missing, unexpected or mis-shaped key,
    or a model whose width is not the authors' (`PWOC3DConfig.width`), before
    any variable is changed.
    """
    width = model.pwoc3d_config.width
    if width != 1.0:
        raise CheckpointError(
            f"{source} holds the authors' full-width network; this model has PWOC3DConfig.width={width:g} "
            f"(build it with width=1.0 to load the authors' weights)"
        )
    variables = checkpoint_variables(model)
    missing = sorted(set(variables) - set(tensors))
    unexpected = sorted(set(tensors) - set(variables))
    mis_shaped = [
        f"{key}: checkpoint {tuple(tensors[key].shape)}, model {tuple(variables[key].shape)}"
        for key in sorted(set(variables) & set(tensors))
        if tuple(tensors[key].shape) != tuple(variables[key].shape)
    ]
    problems = []
    if missing:
        problems.append("missing keys: " + _first_few(missing, ", "))
    if unexpected:
        problems.append("unexpected keys: " + _first_few(unexpected, ", "))
    if mis_shaped:
        problems.append("mis-shaped keys: " + _first_few(mis_shaped, "; "))
    if problems:
        raise CheckpointError(
            f"{source} does not match PWOC-3D variant {model.pwoc3d_config.variant!r} "
            f"({len(missing)} missing, {len(unexpected)} unexpected, "
            f"{len(mis_shaped)} mis-shaped): " + " | ".join(problems)
            + f" | the checkpoint holds {len(tensors)} arrays, under {_scopes(tensors)}"
        )
    factors = _cost_volume_factors(model)
    for key, variable in variables.items():
        value = np.asarray(tensors[key], dtype=np.float64)
        if key in factors:
            value = value * factors[key]
        variable.assign(value.astype(variable.dtype))


def _first_few(items, separator, shown=3):
    """The first `shown` of `items` and how many more: a foreign checkpoint has hundreds."""
    more = f" and {len(items) - shown} more" if len(items) > shown else ""
    return separator.join(items[:shown]) + more


def _scopes(keys, shown=5):
    """The most common top-level scopes of checkpoint `keys`, with their counts: what the file holds."""
    counts = collections.Counter(key.split("/", 1)[0] for key in keys)
    more = f" and {len(counts) - shown} more scopes" if len(counts) > shown else ""
    return ", ".join(f"{scope}/ ({count})" for scope, count in counts.most_common(shown)) + more


def load_authors_checkpoint(model, path):
    """Load the authors' checkpoint at `path` into `model` (weights and mean pixel)."""
    assign_checkpoint(model, read_checkpoint(path), source=f"checkpoint {resolve_checkpoint(path)}")
    return model
