"""Domain adaptation without ground truth: a model trained on one kind of synthetic scene, adapted to another.

Kind A is what `pwoc3d train` trains on (the synthetic recipe's scenes). Kind
B (`KIND_B` below) has smoother and coarser textures, stronger changes of
illumination between frames, larger sideways motions of the objects and a
faster rig. The adaptation sees kind B's images only, written to disk as
stereo sequences; the scores use kind B's ground truth on held-out scenes.

    # 1. a model of kind A (the default run, about 10 minutes)
    pwoc3d train --output runs/kind_a
    # 2. kind B's training images, as a user's stereo rig would give them
    python benchmarks/domain_adaptation.py write runs/kind_b_scenes
    # 3. adapt it on them, self-supervised (about 10 minutes)
    pwoc3d train --recipe self-supervised --data-root runs/kind_b_scenes \\
        --weights runs/kind_a/best.weights.h5 --output runs/adapted
    # 4. score both on held-out scenes of kind B (and of kind A, for what was lost)
    python benchmarks/domain_adaptation.py score runs/kind_a/best.weights.h5 runs/adapted/best.weights.h5

`write` prints the `pwoc3d synthesize` command that writes the same folder.
Figures depend on the machine: it is printed first.
"""

import argparse

from machine import describe

# Kind B's `SceneOptions` (kind A: the synthetic recipe's training scenes).
KIND_B = {
    "texture_falloff": (1.5, 2.5),
    "texel_size": (2.0, 4.0),
    "texture_contrast": (0.15, 0.3),
    "illumination_change": 3.0,
    "object_shift": 0.05,
    "ego_forward": (0.2, 0.4),
}
TRAIN_SEED = 3
# Neither a training seed of the recipes nor the held-out split's.
HELD_OUT_SEED = 2_000_003
SIZE = (128, 256)


def write(folder, scenes):
    from pwoc3d_keras.data.synthetic import SyntheticScenes

    options = " ".join(f'--option {name}="{value}"' for name, value in KIND_B.items())
    print(f"same as: pwoc3d synthesize {folder} --scenes {scenes} --size {SIZE[0]} {SIZE[1]} "
          f"--seed {TRAIN_SEED} {options}")
    SyntheticScenes(scenes, *SIZE, seed=TRAIN_SEED, **KIND_B).write_sequences(folder)


def score(weights, scenes):
    from pwoc3d_keras.data.synthetic import SyntheticScenes
    from pwoc3d_keras.evaluation.scene_flow import format_table
    from pwoc3d_keras.evaluation.scoring import MODEL_ROW, ZERO_ROW
    from pwoc3d_keras.evaluation.scoring import score as score_model
    from pwoc3d_keras.models import load_pwoc3d
    from pwoc3d_keras.training.sources import dataset_split

    splits = {"kind B": SyntheticScenes(scenes, *SIZE, seed=HELD_OUT_SEED, **KIND_B),
              "kind A (held-out)": dataset_split("synthetic", "val")}
    for name, source in splits.items():
        rows = {}
        for path in weights:
            results = score_model(load_pwoc3d(path), source, verbose=0)
            rows[path] = results[MODEL_ROW]
        rows[ZERO_ROW] = results[ZERO_ROW]
        print(f"\n{name}: {len(source)} scenes")
        print(format_table(rows))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = parser.add_subparsers(dest="action", required=True)
    writing = actions.add_parser("write", help="write kind B's training images as stereo sequences")
    writing.add_argument("folder")
    writing.add_argument("--scenes", type=int, default=500, help="training scenes (default 500)")
    scoring = actions.add_parser("score", help="score weights on held-out scenes of kind B and kind A")
    scoring.add_argument("weights", nargs="+", help="weights files, e.g. before and after the adaptation")
    scoring.add_argument("--scenes", type=int, default=32, help="held-out scenes of kind B (default 32)")
    args = parser.parse_args()
    print(describe())
    if args.action == "write":
        write(args.folder, args.scenes)
    else:
        score(args.weights, args.scenes)


if __name__ == "__main__":
    main()
