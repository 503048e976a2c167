"""Seconds per frame of the authors' own PWOC-3D network, for benchmarks/export.py's row beside ours.

It runs in an environment of the authors' code, not ours, and imports none of
pwoc3d_keras: their checkout (github.com/dfki-av/pwoc-3d) on sys.path,
TensorFlow with Keras 2 (the `tf_keras` package, TF_USE_LEGACY_KERAS=1) and
tensorflow-addons, whose `dense_image_warp` their network calls. Their code
does not install as its requirements say (TensorFlow 2.2, tensorflow-addons
0.10); what runs it on current TensorFlow, measured on 2.22:

    python3 -m venv authors-venv && . authors-venv/bin/activate
    pip install tensorflow-cpu==2.22.0 tf-keras==2.22.0 "typeguard<3" packaging
    pip install --no-deps tensorflow-addons==0.23.0   # its last release
    git clone https://github.com/dfki-av/pwoc-3d && git -C pwoc-3d checkout a58f497

tensorflow-addons 0.23 imports Keras 2's internals as `keras.src.engine`,
where TensorFlow >= 2.16 installs Keras 3; this script points that name at
`tf_keras.src.engine` before importing it. Their commits after a58f497 (the
Spring fine-tuning) call `int()` on a (1, 1, 1) tensor, which NumPy 2
refuses, so a58f497 is the last one that runs.

The network is their full variant (with occlusion) at its random
initialisation (a frame's cost does not depend on the weights' values), run
as `tf.function` of their `Network.call`, as benchmarks/export.py runs ours.
Prints one JSON line: the first call's seconds and each timed frame's.

Usage: python authors_network.py CHECKOUT IMAGES.npz [--runs 5]
"""

import argparse
import json
import sys
import time

# Their four inputs, in the order of their `Network.call`.
IMAGE_NAMES = ("left_t0", "right_t0", "left_t1", "right_t1")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkout", help="a checkout of github.com/dfki-av/pwoc-3d (a58f497 or older)")
    parser.add_argument("images", help=".npz of the four images, each (1, height, width, 3) float32")
    parser.add_argument("--runs", type=int, default=5, help="timed frames after the first (default 5)")
    args = parser.parse_args()

    import numpy as np
    import tf_keras.src.engine
    import tf_keras.src.engine.keras_tensor

    sys.modules["keras.src.engine"] = tf_keras.src.engine
    sys.modules["keras.src.engine.keras_tensor"] = tf_keras.src.engine.keras_tensor
    sys.path.insert(0, args.checkout)
    import network
    import tensorflow as tf

    with np.load(args.images) as stored:
        images = [tf.constant(stored[name]) for name in IMAGE_NAMES]
    net = network.Network(occlusion=True)
    forward = tf.function(lambda *views: net(inputs=views))
    start = time.perf_counter()
    forward(*images).numpy()
    first = time.perf_counter() - start
    times = []
    for _ in range(args.runs):
        start = time.perf_counter()
        forward(*images).numpy()
        times.append(time.perf_counter() - start)
    print(json.dumps({"first_s": first, "times_s": times}))


if __name__ == "__main__":
    main()
