"""Moving weights between PWOC-3D variants, for staged training and fine-tuning.

The variants name their layers alike ("feature_pyramid_network",
"scene_flow_estimator_6" ... "_2", "context_network", "preprocessing"); the
full model adds "occlusion_estimator_6" ... "_2". A layer's weights pass from
one model to the other where both have a layer of that name.
"""

import numpy as np

from pwoc3d_keras.errors import CheckpointError


def copy_shared_weights(source, target, skip=()):
    """Copy the weights of every layer that `source` and `target` share by name.

    Args:
        source, target: PWOC-3D models (e.g. "fpn" and "full").
        skip: names of layers to leave as they are in `target`.

    Returns:
        The names of the copied layers, in `target`'s order.

    Raises:
        CheckpointError: a shared layer's weights differ in number or shape,
            no layer was shared, or a copied value did not arrive intact.
    """
    source_layers = {layer.name: layer for layer in source.layers if layer.weights}
    copied = []
    for layer in target.layers:
        if not layer.weights or layer.name not in source_layers or layer.name in skip:
            continue
        values = source_layers[layer.name].get_weights()
        shapes = [tuple(w.shape) for w in layer.weights]
        if [v.shape for v in values] != shapes:
            raise CheckpointError(
                f"layer {layer.name!r}: {source.name} has weight shapes {[v.shape for v in values]}, "
                f"{target.name} has {shapes}"
            )
        layer.set_weights(values)
        if not all(np.array_equal(a, b) for a, b in zip(values, layer.get_weights())):
            raise CheckpointError(f"layer {layer.name!r}: the copied weights differ from {source.name}'s")
        copied.append(layer.name)
    if not copied:
        raise CheckpointError(f"{source.name} and {target.name} share no layer with weights")
    return copied
