"""One line describing the machine a benchmark ran on: CPU model, cores, bfloat16 units, versions.

Figures are comparable only within one run on one machine: our machines are
Intel Xeons with AMX (bfloat16 matrix units) or AMD EPYCs with AVX512_BF16 only.
"""

import os
import platform

BF16_FLAGS = ("amx_bf16", "amx_tile", "avx512_bf16")
# The float32 and int8 vector units, which set a convolution's peak on CPUs without bfloat16 ones.
VECTOR_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "amx_int8")


def cpu_model_and_flags():
    """(model name, the set of its flags), read from /proc/cpuinfo on Linux."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    model = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
    except OSError:
        pass
    return model, flags


def describe():
    """E.g. 'AMD EPYC, 2 cores, bf16: avx512_bf16, vector: avx2, fma, avx512f, Python 3.11.7'."""
    model, flags = cpu_model_and_flags()
    bf16 = [flag for flag in BF16_FLAGS if flag in flags]
    vector = [flag for flag in VECTOR_FLAGS if flag in flags]
    return (f"{model}, {os.cpu_count()} cores, bf16: {', '.join(bf16) or 'none'}, "
            f"vector: {', '.join(vector) or 'none'}, Python {platform.python_version()}")
