"""Gradients of a scalar function: by the active backend's autodiff, and numerically.

The layers are written in `keras.ops`, so their gradients come from whichever
backend runs the tests; `gradient` asks that backend's own machinery, and
`central_differences` gives the independent reference it is checked against.
"""

import keras
import numpy as np
from keras import ops


def gradient(fn, x):
    """d fn(x) / dx by the backend's autodiff.

    Args:
        fn: maps a tensor shaped like `x` to a scalar tensor, in `keras.ops`.
        x: NumPy array, the point of evaluation.

    Returns:
        NumPy array shaped like `x`.
    """
    backend = keras.backend.backend()
    if backend == "tensorflow":
        import tensorflow as tf

        x = tf.convert_to_tensor(x)
        with tf.GradientTape() as tape:
            tape.watch(x)
            value = fn(x)
        return tape.gradient(value, x).numpy()
    if backend == "jax":
        import jax

        return np.asarray(jax.jit(jax.grad(fn))(jax.numpy.asarray(x)))
    if backend == "torch":
        import torch

        x = torch.tensor(x, requires_grad=True)
        (grad,) = torch.autograd.grad(fn(x), x)
        return grad.numpy()
    raise NotImplementedError(f"no autodiff helper for the Keras backend {backend!r}")


def central_differences(fn, x, eps):
    """d fn(x) / dx by central differences, one element of `x` at a time.

    The step is divided by what `x + eps` and `x - eps` actually differ by in
    `x`'s dtype, so float32 rounding of the step does not bias the quotient.
    """
    if keras.backend.backend() == "jax":
        import jax

        # Eager JAX dispatches every small op separately; one compiled
        # function makes the many evaluations cheap.
        fn = jax.jit(fn)
    grad = np.zeros(x.shape, dtype=np.float64)
    for index in np.ndindex(x.shape):
        plus, minus = x.copy(), x.copy()
        plus[index] += eps
        minus[index] -= eps
        rise = _value(fn, plus) - _value(fn, minus)
        grad[index] = rise / (float(plus[index]) - float(minus[index]))
    return grad


def _value(fn, x):
    return float(ops.convert_to_numpy(fn(ops.convert_to_tensor(x))))
