"""Write TF2 object-based checkpoints with the authors' key layout, for tests.

The authors' keys are object-graph paths (`a/b/c/.ATTRIBUTES/VARIABLE_VALUE`);
attaching `tf.Variable`s to nested trackable objects along the same paths
makes `tf.train.Checkpoint` write exactly those keys.
"""

import pathlib

import tensorflow as tf

SUFFIX = "/.ATTRIBUTES/VARIABLE_VALUE"


def write_checkpoint(prefix, tensors):
    """Write `tensors` (key -> array) as a checkpoint at `prefix`; returns the prefix.

    Like legacy tf.keras `save_weights`, it also names the prefix in its
    folder's `checkpoint` file, so that the folder resolves to it.
    """
    root = tf.Module()
    nodes = {(): root}
    for key, value in tensors.items():
        assert key.endswith(SUFFIX), key
        *parents, leaf = key[: -len(SUFFIX)].split("/")
        node = root
        for depth in range(len(parents)):
            path = tuple(parents[: depth + 1])
            if path not in nodes:
                nodes[path] = tf.Module()
                setattr(node, parents[depth], nodes[path])
            node = nodes[path]
        setattr(node, leaf, tf.Variable(value))
    written = pathlib.Path(tf.train.Checkpoint(root=root).write(prefix))
    (written.parent / "checkpoint").write_text(
        f'model_checkpoint_path: "{written.name}"\nall_model_checkpoint_paths: "{written.name}"\n'
    )
    return str(written)
