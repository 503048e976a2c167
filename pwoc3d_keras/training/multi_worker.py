"""PWOC-3D's `fit` under `tf.distribute.MultiWorkerMirroredStrategy` with several workers.

Keras 3.16's TensorFlow trainer cannot `fit` any model under this strategy once
it has two or more workers (keras-team/keras#20585). Two calls fail, and
`MultiWorkerPWOC3D` steps around each through the model's own methods,
leaving Keras untouched:

1. Before the first step, `_maybe_symbolic_build` averages one distributed
   input batch with a single `strategy.reduce` call, which under this
   strategy takes one tensor, not the nested dictionaries PWOC-3D reads. That
   batch only gives the symbolic build its shapes, so this model hands it the
   batch of its first local replica instead.
2. After every step, the scalar logs (loss, metrics) are averaged over the
   replicas by `strategy.reduce("MEAN", value, axis=0)`, and a scalar has no
   axis 0. This model's `train_step` and `test_step` return each log as a
   vector of one element; their mean over axis 0 is then the scalar the
   callbacks expect: the mean over the replicas, as Keras computes it under
   `MirroredStrategy` on one host.

tests/training/test_distribution.py runs two workers on 127.0.0.1 and compares
three SGD steps with one device's; it fails if a later Keras changes either call.
"""

import tensorflow as tf
from keras import tree

from pwoc3d_keras.models import PWOC3D


def _local_value(value):
    if isinstance(value, tf.distribute.DistributedValues):
        return tf.distribute.get_strategy().experimental_local_results(value)[0]
    return value


def _as_vectors(logs):
    return {name: tf.reshape(value, (1,)) for name, value in logs.items()}


class MultiWorkerPWOC3D(PWOC3D):
    """`PWOC3D` for `fit` under a MultiWorkerMirroredStrategy of several workers (module docstring)."""

    def train_step(self, data):
        return _as_vectors(super().train_step(data))

    def test_step(self, data):
        return _as_vectors(super().test_step(data))

    def _maybe_symbolic_build(self, iterator=None, data_batch=None):
        if iterator is not None:
            for _, _, batches in iterator:
                data_batch = tree.map_structure(_local_value, next(batches))
                break
        with self.distribute_strategy.scope():
            self._symbolic_build(data_batch=data_batch)
