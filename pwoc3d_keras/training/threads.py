"""How many CPU threads one TensorFlow operation may use during training.

TensorFlow runs a graph with two thread pools: inter-op threads run
independent operations side by side, and intra-op threads split one
operation (a convolution, a matmul) over the cores. By default both use every
core. A PWOC-3D step at the synthetic recipe's size (128x256, batch 1) is
about 10,000 operations of a few microseconds each, too small for splitting
to pay for its hand-offs; with one thread per operation the cores instead run
independent operations at once (the four feature towers, a level's warps and
cost volumes). Measured on a 2-core Xeon (TensorFlow, float32, fpn variant,
`train_on_batch`): 0.388 s a step by default, 0.261 s with one intra-op
thread, 0.564 s with one intra-op and one inter-op thread. Larger frames
(the authors' 512x960 crops) have operations large enough to split, so only
the synthetic recipe sets it (`TrainingRecipe.intra_op_threads`).
"""

import warnings

import keras


def set_intra_op_threads(threads):
    """Let each TensorFlow CPU operation use at most `threads` threads; None keeps TensorFlow's default.

    Does nothing on the JAX and PyTorch backends. TensorFlow fixes its
    thread pools when it first runs an operation; called after that, this
    warns and leaves them as they are, since the numbers do not depend on
    them, only the speed.
    """
    if threads is None or keras.backend.backend() != "tensorflow":
        return
    import tensorflow as tf

    if tf.config.threading.get_intra_op_parallelism_threads() == threads:
        return
    try:
        tf.config.threading.set_intra_op_parallelism_threads(threads)
    except RuntimeError:
        warnings.warn(
            f"TensorFlow has already started, so its operations keep their default threads instead of "
            f"{threads}; training steps on small frames run slower. Call "
            f"pwoc3d_keras.training.threads.set_intra_op_threads({threads}) before any TensorFlow work.",
            stacklevel=2,
        )
