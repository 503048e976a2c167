"""A child process of tests/training/test_distribution.py.

Device counts must be set before the backend starts, so each distributed
check runs in its own interpreter:

    python distributed_child.py compare DISTRIBUTE FOLDER
        trains a few steps on one device and under DISTRIBUTE from the same
        weights and data, and writes FOLDER/compare.json: the largest
        |difference| of each weight, relative to that weight's largest |value|.
        "mirrored" gets two logical CPU devices; JAX its devices from XLA_FLAGS;
        PyTorch and "multi-worker" run as one of two processes, the chief writes.
    python distributed_child.py train DISTRIBUTE FOLDER
        `pwoc3d_keras.training.train` under DISTRIBUTE: two epochs of two
        steps into FOLDER/run (under PyTorch, as one of two processes).
    python distributed_child.py cli WATCHED LOG ARGUMENTS...
        `pwoc3d ARGUMENTS` with the synthetic recipe shrunk to 64x128 frames
        (KERAS_DISTRIBUTION_* from the environment); every file this process
        creates, opens for writing, renames or deletes under the folder
        WATCHED is listed in the file LOG (Python's audit events).
"""

import dataclasses
import json
import os
import sys

import keras
import numpy as np

if keras.backend.backend() == "tensorflow" and sys.argv[1] != "cli" and sys.argv[2] == "mirrored":
    import tensorflow as tf

    (cpu,) = tf.config.list_physical_devices("CPU")
    tf.config.set_logical_device_configuration(cpu, [tf.config.LogicalDeviceConfiguration()] * 2)

if keras.backend.backend() == "torch":
    import torch

    # One CPU thread per process, as one device per process. With two threads
    # PyTorch's CPU kernels do not repeat their float32 sums from run to run,
    # and this network's gradient jumps at that level (scaling every weight by
    # 1 + 1e-5 noise changes a gradient by 1 %), so two runs of the same three
    # steps ended up to 1.4e-2 of a weight apart; with one thread they repeat.
    torch.set_num_threads(1)

from pwoc3d_keras import cli  # noqa: E402
from pwoc3d_keras.models import PWOC3D, PWOC3DConfig  # noqa: E402
from pwoc3d_keras.training import recipes  # noqa: E402
from pwoc3d_keras.training.distribution import make_distribution  # noqa: E402
from pwoc3d_keras.training.losses import multiscale_loss  # noqa: E402
from pwoc3d_keras.training.pipeline import make_dataset  # noqa: E402
from pwoc3d_keras.training.sources import recipe_sources  # noqa: E402
from pwoc3d_keras.training.trainer import train  # noqa: E402


# 128 px wide: the OpenCV baseline of the final table searches 64 disparities.
TINY_SCENES = {"frame_size": (64, 128), "synthetic_size": (8, 4)}
# SGD steps on one device before the comparison's start (see `compare`).
WARM_UP_STEPS = 3


def _weights(model):
    """{"index:path": value}; paths alone repeat across the sub-networks."""
    return {f"{index}:{variable.path}": keras.ops.convert_to_numpy(variable)
            for index, variable in enumerate(model.weights)}


def compare(distribute, folder):
    """Three SGD steps of the basic variant on one device and under `distribute`, from the same weights."""
    # Two training scenes in a fixed order, batch 2, no crops or augmentation:
    # every batch holds both, so both runs see the same batches although Keras'
    # TensorFlow trainer draws one batch under a strategy to build the model,
    # and each replica always gets the same scene. (Shuffled as the trainer
    # shuffles, the multi-worker run parted from one device by about a whole
    # step in 3 of 13 runs.) SGD, not the recipe's Adam: Adam divides each
    # gradient by its own size, so a weight whose gradient is at rounding level
    # moves by +-lr on either run and a bound on the weights tests nothing.
    # The runs start from a fixed initialisation after three SGD steps on one
    # device (WARM_UP_STEPS): the first steps from a random initialisation are
    # large and amplify the runs' rounding differences. From the
    # initialisation itself, two replicas and one device parted by 1.7e-2 of a
    # weight on JAX and 1.2e-2 on PyTorch (an AMD EPYC); after one step
    # 4.7e-4 on JAX, after three 5.6e-7 on JAX and 9.0e-7 on PyTorch.
    # MultiWorkerMirroredStrategy must exist before TensorFlow's first
    # operation; PyTorch's process group starts after the one-device run, so
    # that Keras does not wrap that run in DistributedDataParallel.
    distributions = {"many": make_distribution(distribute)} if distribute == "multi-worker" else {}
    recipe = recipes.get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(2, 2), batch_size=2,
                                crop_size=None, augment=False, vertical_flip=False, temporal_flip=False)
    train_source, _ = recipe_sources(recipe, None, seed=0)

    def fit(model, steps):
        losses, loss_weights = multiscale_loss(recipe.loss, recipe.loss_weights)
        model.compile(optimizer=keras.optimizers.SGD(0.01), loss=losses, loss_weights=loss_weights)
        batches = make_dataset(train_source, batch_size=recipe.batch_size, repeat=True,
                               output_keys=list(model.output))
        model.fit(batches, epochs=1, steps_per_epoch=steps, verbose=0)
        return _weights(model)

    keras.utils.set_random_seed(0)
    start = fit(PWOC3D(PWOC3DConfig(variant="basic")), WARM_UP_STEPS)
    trained = {}
    for key, name in (("one", "none"), ("many", distribute)):
        distribution = distributions.get(key) or make_distribution(name)
        replicas = distribution.replicas
        with distribution.scope():
            model = distribution.model_class(PWOC3DConfig(variant="basic"))
            model.set_weights(list(start.values()))
            trained[key] = fit(model, 3)
    one, many = trained["one"], trained["many"]

    def relative(a, b):
        return {path: float(np.max(np.abs(a[path] - b[path])) / max(float(np.max(np.abs(a[path]))), 1e-12))
                for path in a}

    if distribution.is_chief:
        with open(os.path.join(folder, "compare.json"), "w") as f:
            json.dump({"difference": relative(one, many), "moved": relative(one, start),
                       "replicas": replicas}, f)


def run_train(distribute, folder):
    recipe = recipes.get_recipe("synthetic", frame_size=(64, 64), synthetic_size=(4, 2), batch_size=2,
                                steps_per_epoch=2)
    # A budget that never runs out, so that every step asks all processes whether to stop (a collective);
    # `epochs` counts the run in epochs, where the synthetic recipe would follow the budget.
    train(recipe, os.path.join(folder, "run"), variant="basic", staged=False, epochs=2, verbose=0,
          distribute=distribute, time_budget=3600)


_WRITING_EVENTS = ("os.rename", "os.remove", "os.mkdir", "os.rmdir", "os.truncate", "shutil.copyfile")


def _watch_writes(folder, log):
    folder = os.path.abspath(folder)

    def inside(path):
        return isinstance(path, (str, bytes, os.PathLike)) and os.path.abspath(os.fsdecode(path)).startswith(folder)

    def hook(event, args):
        if event == "open":
            path, mode, flags = args
            writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                isinstance(flags, int) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT))
            paths = [path] if writing else []
        elif event in _WRITING_EVENTS:
            paths = list(args[:2])
        else:
            return
        for path in paths:
            if inside(path):
                with open(log, "a") as f:
                    f.write(f"{event} {os.fsdecode(path)}\n")

    sys.addaudithook(hook)


def run_cli(watched, log, argv):
    open(log, "w").close()
    _watch_writes(watched, log)
    recipes.RECIPES["synthetic"] = dataclasses.replace(recipes.RECIPES["synthetic"], **TINY_SCENES)
    sys.exit(cli.main(argv))


if __name__ == "__main__":
    if sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "train":
        run_train(sys.argv[2], sys.argv[3])
    else:
        run_cli(sys.argv[2], sys.argv[3], sys.argv[4:])
