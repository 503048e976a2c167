"""The dtype policy a PWOC-3D network is built with, through Keras' own dtype policies.

Every convolution, and the concatenations and sums between them, gets the
network's policy as `dtype=`: under "mixed_bfloat16" or "mixed_float16" its
weights stay float32 and it computes in the half type. The layers that need
float32 (the warps, the cost volumes and occlusion masking, the
pre/postprocessing resizes, the outputs) carry an explicit float32 policy, so
Keras casts their inputs up. The weights are float32 under every policy, so
one weights file loads into all of them.
"""

import keras

from pwoc3d_keras.constants import PRECISIONS

# The policy of the float32 islands, whatever the network's.
FLOAT32 = "float32"


def resolve_policy(dtype_policy=None):
    """The name of the policy to build with: `dtype_policy`, else Keras' global one.

    Raises ValueError for a policy PWOC-3D does not run under (e.g. "bfloat16",
    which would also store the weights in bfloat16).
    """
    name = keras.config.dtype_policy().name if dtype_policy is None else dtype_policy
    if name not in PRECISIONS.values():
        source = "the global Keras dtype policy" if dtype_policy is None else "dtype_policy"
        raise ValueError(f"{source} is {name!r}; PWOC-3D runs under {tuple(PRECISIONS.values())}")
    return name


def compute_dtype(dtype_policy):
    """The dtype a layer of policy `dtype_policy` computes in ("float32", "bfloat16", "float16")."""
    return keras.DTypePolicy(dtype_policy).compute_dtype


def sub_network(inputs, outputs, name, dtype_policy):
    """A functional sub-network that reports `dtype_policy` as its own.

    Keras builds a functional model with the global policy and offers no
    argument for it; its layers carry their own. Setting it makes the model
    say what it computes in (and it is what `compile` reads to add loss scaling).

    Build the sub-network's layers inside `keras.name_scope(name)`: their
    weights' paths then start with `name/` and are unique in the whole model
    (estimators of every level share layer names such as `conv1`). PyTorch
    registers a model's parameters by path, so with repeated paths it keeps one
    weight per path and `zero_grad` leaves the others' gradients to add up
    across training steps.
    """
    model = keras.Model(inputs, outputs, name=name)
    model.dtype_policy = dtype_policy
    return model
