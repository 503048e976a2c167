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
# CPU flags (as Linux names them in /proc/cpuinfo) of instructions that
# multiply bfloat16 natively: x86's AVX512_BF16 and AMX, Arm's BF16. Without
# them oneDNN and XLA convert every operand to float32 and back.
BFLOAT16_CPU_FLAGS = frozenset({"avx512_bf16", "amx_bf16", "bf16"})
# A 375x1242 frame, TensorFlow, on a 2-core Intel Xeon (Ice Lake) without them
# (docs/precision.md): bfloat16 took 3.649 s, float32 1.214 s.
SLOW_BFLOAT16_RATIO = 3.0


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


def cpu_flags(cpuinfo="/proc/cpuinfo"):
    """The CPU's feature flags as Linux reports them ("flags" on x86, "Features" on Arm); None if unknown."""
    try:
        with open(cpuinfo) as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in ("flags", "Features"):
                    return frozenset(value.split())
    except OSError:
        pass
    return None


def slow_bfloat16_reason(devices=None, cpuinfo="/proc/cpuinfo"):
    """Why bfloat16 would run slower than float32 here, or None when it should not.

    It does on a CPU without native bfloat16 products (`BFLOAT16_CPU_FLAGS`).
    `devices` defaults to `keras.distribution.list_devices()` (accelerators
    first, CPUs only when there are none); a CPU whose flags `cpuinfo` does not
    give (not Linux) is not judged.
    """
    devices = keras.distribution.list_devices() if devices is None else devices
    if not all(str(device).lower().startswith("cpu") for device in devices):
        return None
    flags = cpu_flags(cpuinfo)
    if flags is None or flags & BFLOAT16_CPU_FLAGS:
        return None
    return (f"this CPU has no bfloat16 instructions (AVX512_BF16, AMX or Arm BF16), so bfloat16 runs about "
            f"{SLOW_BFLOAT16_RATIO:g}x slower than float32 here (docs/precision.md); use --precision float32")
