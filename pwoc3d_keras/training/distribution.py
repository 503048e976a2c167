"""Training on several devices and hosts, with the engine each Keras backend offers.

| `distribute`    | backend    | engine                             | replicas                             |
| --------------- | ---------- | ---------------------------------- | ------------------------------------ |
| "none"          | any        | one device                         | 1                                    |
| "mirrored"      | TensorFlow | `tf.distribute.MirroredStrategy`   | the GPUs of this host (else its CPU) |
| "data-parallel" | JAX        | `keras.distribution.DataParallel`  | every device of every process        |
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
  keras-team/keras#20585).

JAX runs over several processes (hosts) when `KERAS_DISTRIBUTION_JOB_ADDRESSES`,
`KERAS_DISTRIBUTION_NUM_PROCESSES` and `KERAS_DISTRIBUTION_PROCESS_ID` are set
(`keras.distribution.initialize` reads them). Process 0, the chief, writes
every output into the run's folder, which all processes read and must share.
Under JAX, saving and loading the weights are collectives that every process
must join: the others write the same files into a scratch folder they then
delete (`Distribution.is_chief`), and each decision to stop is agreed by all
(`Distribution.any_process`).
"""

import contextlib
import dataclasses
import os

import keras

from pwoc3d_keras.constants import DISTRIBUTIONS
from pwoc3d_keras.errors import PWOC3DError

_BACKENDS = {"mirrored": "tensorflow", "multi-worker": "tensorflow", "data-parallel": "jax"}
_JAX_PROCESS_VARIABLES = ("KERAS_DISTRIBUTION_JOB_ADDRESSES", "KERAS_DISTRIBUTION_NUM_PROCESSES")


@dataclasses.dataclass(frozen=True)
class Distribution:
    """How a run spreads over devices.

    Attributes:
        name: one of `constants.DISTRIBUTIONS`.
        replicas: the model copies; each takes batch / replicas samples of a batch.
        scope: a context-manager factory; models and optimizers made inside it are distributed.
        processes: the processes of the run (one per host).
        is_chief: whether this process writes the run's outputs.
        any_process: flag -> whether it is set in any process; a collective
            when there are several, so all must call it at the same point.
    """

    name: str
    replicas: int
    scope: object
    processes: int = 1
    is_chief: bool = True
    any_process: object = bool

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
            "loss over axis 0 and fails, keras-team/keras#20585); train on several hosts with the JAX "
            "backend instead: KERAS_BACKEND=jax, --distribute data-parallel and the KERAS_DISTRIBUTION_* "
            "variables (docs/distributed.md)"
        )
    if name == "mirrored":
        import tensorflow as tf

        strategy = tf.distribute.MirroredStrategy()
        return Distribution(name, strategy.num_replicas_in_sync, strategy.scope)
    return _data_parallel()


def _data_parallel():
    import jax

    if all(os.environ.get(variable) for variable in _JAX_PROCESS_VARIABLES):
        # The CPUs of several processes exchange through gloo; GPUs and TPUs
        # keep their own collectives.
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        keras.distribution.initialize()
    devices = keras.distribution.list_devices()
    scope = keras.distribution.DataParallel(devices=devices).scope
    processes = jax.process_count()
    if processes == 1:
        return Distribution("data-parallel", len(devices), scope)

    def any_process(flag):
        from jax.experimental import multihost_utils

        return bool(multihost_utils.process_allgather(jax.numpy.asarray(bool(flag))).any())

    return Distribution("data-parallel", len(devices), scope, processes, jax.process_index() == 0, any_process)
