"""Training on several devices and hosts, with the engine each Keras backend offers.

| `distribute`    | backend    | engine                                        | replicas                             |
| --------------- | ---------- | --------------------------------------------- | ------------------------------------ |
| "none"          | any        | one device                                    | 1                                    |
| "mirrored"      | TensorFlow | `tf.distribute.MirroredStrategy`              | the GPUs of this host (else its CPU) |
| "multi-worker"  | TensorFlow | `tf.distribute.MultiWorkerMirroredStrategy`   | every device of every worker         |
| "data-parallel" | JAX        | `keras.distribution.DataParallel`             | every device of every process        |
| "data-parallel" | PyTorch    | `keras.distribution.DataParallel`, run by     | one per process                      |
|                 |            | Keras as `DistributedDataParallel`            |                                      |

Each is synchronous data parallelism: every replica holds all the weights,
takes its slice of each batch, and the gradients are averaged before every
update, so a run of global batch B on N replicas follows the one-device run of
batch B. The batch size of a recipe is that global batch and must divide by
the replicas; the learning rate stays the recipe's.

Processes (hosts): "multi-worker" reads `TF_CONFIG` (two workers or more) and
trains `multi_worker.MultiWorkerPWOC3D`, which steps around two calls of Keras'
TensorFlow trainer that fail under that strategy (keras-team/keras#20585).
"data-parallel" runs over several processes when
`KERAS_DISTRIBUTION_JOB_ADDRESSES`, `KERAS_DISTRIBUTION_NUM_PROCESSES` and
`KERAS_DISTRIBUTION_PROCESS_ID` are set (`keras.distribution.initialize` reads
them); under PyTorch also when `torchrun` started the processes (its
`WORLD_SIZE`, `RANK`, `MASTER_ADDR`, `MASTER_PORT`), and only so: PyTorch runs
one process per device, over gloo on CPUs and NCCL on GPUs. Each engine shards
the tf.data pipeline between the processes. Process 0, the chief, writes every
output into the run's folder, which all processes read and must share. Saving
and loading the weights may be collectives that every process must join (they
are under JAX and TensorFlow's strategies): the others write the same files
into a scratch folder they then delete (`Distribution.is_chief`), and each
decision to stop is agreed by all (`Distribution.any_process`).
"""

import contextlib
import dataclasses
import os

import keras

from pwoc3d_keras.constants import DISTRIBUTIONS
from pwoc3d_keras.errors import PWOC3DError
from pwoc3d_keras.models import PWOC3D

_BACKENDS = {"mirrored": ("tensorflow",), "multi-worker": ("tensorflow",), "data-parallel": ("jax", "torch")}
_PROCESS_VARIABLES = ("KERAS_DISTRIBUTION_JOB_ADDRESSES", "KERAS_DISTRIBUTION_NUM_PROCESSES")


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
        model_class: the `PWOC3D` class the run trains (multi_worker.py's
            under "multi-worker").
    """

    name: str
    replicas: int
    scope: object
    processes: int = 1
    is_chief: bool = True
    any_process: object = bool
    model_class: type = PWOC3D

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
    if backend not in _BACKENDS[name]:
        needed = " or ".join(_BACKENDS[name])
        raise PWOC3DError(
            f"--distribute {name} needs the {needed} backend (KERAS_BACKEND={_BACKENDS[name][0]}); "
            f"this process runs {backend}"
        )
    if name == "multi-worker":
        return _multi_worker()
    if name == "mirrored":
        import tensorflow as tf

        strategy = tf.distribute.MirroredStrategy()
        return Distribution(name, strategy.num_replicas_in_sync, strategy.scope)
    if backend == "torch":
        return _torch_data_parallel()
    return _jax_data_parallel()


def _multi_worker():
    import tensorflow as tf

    from pwoc3d_keras.training.multi_worker import MultiWorkerPWOC3D

    cluster = tf.distribute.cluster_resolver.TFConfigClusterResolver()
    workers = cluster.cluster_spec().num_tasks("worker") if "worker" in cluster.cluster_spec().jobs else 0
    if workers < 2:
        raise PWOC3DError(
            "--distribute multi-worker trains over several hosts: set TF_CONFIG in each process with the "
            "cluster's workers and this process's index (docs/distributed.md); one host's devices train "
            "with --distribute mirrored"
        )
    strategy = tf.distribute.MultiWorkerMirroredStrategy(cluster_resolver=cluster)

    def any_process(flag):
        flags = strategy.run(lambda: tf.constant(1 if flag else 0))
        # tf.distribute reduces by SUM or MEAN only.
        return bool(strategy.reduce("SUM", flags, axis=None))

    return Distribution("multi-worker", strategy.num_replicas_in_sync, strategy.scope, workers,
                        cluster.task_id == 0, any_process, MultiWorkerPWOC3D)


def _several_processes():
    return all(os.environ.get(variable) for variable in _PROCESS_VARIABLES)


def _jax_data_parallel():
    import jax

    if _several_processes():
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


def _torch_data_parallel():
    import torch

    if not (_several_processes() or os.environ.get("WORLD_SIZE")):
        raise PWOC3DError(
            "--distribute data-parallel under PyTorch runs one process per device: start them with torchrun "
            "(torchrun --nproc-per-node N -m pwoc3d_keras.cli train ...) or set KERAS_DISTRIBUTION_JOB_ADDRESSES, "
            "KERAS_DISTRIBUTION_NUM_PROCESSES and KERAS_DISTRIBUTION_PROCESS_ID in each (docs/distributed.md)"
        )
    keras.distribution.initialize()
    devices = keras.distribution.list_devices()
    scope = keras.distribution.DataParallel(devices=devices).scope

    def any_process(flag):
        value = torch.tensor([1 if flag else 0])
        torch.distributed.all_reduce(value, op=torch.distributed.ReduceOp.MAX)
        return bool(value.item())

    processes = torch.distributed.get_world_size()
    return Distribution("data-parallel", processes, scope, processes, torch.distributed.get_rank() == 0, any_process)
