"""Training on the several devices of one host, with the engine each Keras backend offers.

| `distribute`    | backend    | engine                             | replicas                             |
| --------------- | ---------- | ---------------------------------- | ------------------------------------ |
| "none"          | any        | one device                         | 1                                    |
| "mirrored"      | TensorFlow | `tf.distribute.MirroredStrategy`   | the GPUs of this host (else its CPU) |
| "data-parallel" | JAX        | `keras.distribution.DataParallel`  | the devices of this process          |
| "multi-worker"  | TensorFlow | refused (below)                    |                                      |

Each is synchronous data parallelism: every replica holds all the weights,
takes its slice of each batch, and the gradients are averaged before every
update, so a run of global batch B on N replicas follows the one-device run of
batch B. The batch size of a recipe is that global batch and must divide by
the replicas; the learning rate stays the recipe's.

Refused, each with its reason, rather than run on one device:
- the PyTorch backend: the installed Keras' PyTorch distribution (DTensor
  over `torch.distributed`) is experimental, and this package does not test it;
- "multi-worker": Keras 3.16 cannot `fit` under
  `tf.distribute.MultiWorkerMirroredStrategy` with more than one worker (its
  TensorFlow trainer averages each scalar log over axis 0;
  keras-team/keras#20585);
- JAX over several processes (`KERAS_DISTRIBUTION_NUM_PROCESSES` > 1): the
  trainer does not yet run its writes and final scoring as the collectives
  that arrays spread over several processes need.
"""

import contextlib
import dataclasses
import os

import keras

from pwoc3d_keras.constants import DISTRIBUTIONS
from pwoc3d_keras.errors import PWOC3DError

_BACKENDS = {"mirrored": "tensorflow", "multi-worker": "tensorflow", "data-parallel": "jax"}


@dataclasses.dataclass(frozen=True)
class Distribution:
    """How a run spreads over devices.

    Attributes:
        name: one of `constants.DISTRIBUTIONS`.
        replicas: the model copies; each takes batch / replicas samples of a batch.
        scope: a context-manager factory; models and optimizers made inside it are distributed.
    """

    name: str
    replicas: int
    scope: object

    def check_batch_size(self, batch_size):
        """Raise PWOC3DError unless the global `batch_size` splits evenly over the replicas."""
        if batch_size % self.replicas:
            raise PWOC3DError(
                f"--distribute {self.name} runs {self.replicas} replicas; the batch size (the global batch, "
                f"split over them) must be a multiple of {self.replicas}, got {batch_size}"
            )


def make_distribution(name="none"):
    """The `Distribution` called `name` for the running Keras backend.

    Raises:
        PWOC3DError: an unknown name, or one the running backend or this
            package cannot run (see the module docstring).
    """
    if name not in DISTRIBUTIONS:
        raise PWOC3DError(f"unknown distribution {name!r}; choose one of {DISTRIBUTIONS}")
    if name == "none":
        return Distribution(name, 1, contextlib.nullcontext)
    backend = keras.backend.backend()
    if backend != _BACKENDS[name]:
        if backend == "torch":
            raise PWOC3DError(
                f"--distribute {name} is not available under the PyTorch backend: this package distributes "
                "training with tf.distribute (KERAS_BACKEND=tensorflow) or keras.distribution "
                "(KERAS_BACKEND=jax); Keras' PyTorch distribution is experimental and untested here"
            )
        raise PWOC3DError(
            f"--distribute {name} needs the {_BACKENDS[name]} backend (KERAS_BACKEND={_BACKENDS[name]}); "
            f"this process runs {backend}"
        )
    if name == "multi-worker":
        raise PWOC3DError(
            "--distribute multi-worker: the installed Keras cannot fit under tf.distribute."
            "MultiWorkerMirroredStrategy with several workers (its TensorFlow trainer averages the scalar "
            "loss over axis 0 and fails, keras-team/keras#20585); train on the GPUs of one host with "
            "--distribute mirrored"
        )
    if name == "mirrored":
        import tensorflow as tf

        strategy = tf.distribute.MirroredStrategy()
        return Distribution(name, strategy.num_replicas_in_sync, strategy.scope)
    processes = int(os.environ.get("KERAS_DISTRIBUTION_NUM_PROCESSES") or 1)
    if processes > 1:
        raise PWOC3DError(
            f"--distribute data-parallel over {processes} processes (KERAS_DISTRIBUTION_NUM_PROCESSES) is not "
            "supported yet: the devices of one process only (all GPUs of one host)"
        )
    devices = keras.distribution.list_devices()
    return Distribution(name, len(devices), keras.distribution.DataParallel(devices=devices).scope)
