"""How well each visibility source of the self-supervised loss finds the true occlusions of the held-out scenes.

For weights of a full PWOC-3D, on the held-out synthetic scenes, prints the
ROC AUC and best F1 (`evaluation.occlusion`) against the rendered occlusion
masks of:

- "network masks": the model's level-2 occlusion masks (`visibility="network"`);
- "geometric, estimate": `visibility.projected_visibility` of the model's own
  scene flow at the input size (`visibility="geometric"`);
- "geometric, ground truth": the same from the true scene flow, the best
  the z-buffer can do (no weights needed).

The geometric visibility is 0 or 1, so its AUC is that of one threshold.

    python benchmarks/visibility_accuracy.py [WEIGHTS] [--scenes 16]
"""

import argparse
import os

os.environ.setdefault("KERAS_BACKEND", "tensorflow")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import numpy as np  # noqa: E402
from keras import ops  # noqa: E402

from machine import describe  # noqa: E402
from pwoc3d_keras.contract import GT_OCCLUSION, GT_SCENE_FLOW, PRED_OCCLUSION, PRED_SCENE_FLOW  # noqa: E402
from pwoc3d_keras.evaluation.occlusion import OcclusionEvaluator, format_occlusion_table  # noqa: E402
from pwoc3d_keras.layers.warp import warp_displacement  # noqa: E402
from pwoc3d_keras.models.pwoc3d import WARPED  # noqa: E402
from pwoc3d_keras.training.sources import dataset_split  # noqa: E402
from pwoc3d_keras.training.visibility import projected_visibility  # noqa: E402


def geometric_visibility(scene_flow):
    """(height, width, 3) visibility in OCCLUSION_VIEWS of a (height, width, 4) scene flow in pixels."""
    estimate = ops.convert_to_tensor(scene_flow[None] / 20.0)
    views = []
    for view, mode in WARPED:
        dx, dy = warp_displacement(estimate, mode, 0)
        disparity = estimate[..., 2 if view == "right_t0" else 3] * 20.0
        views.append(ops.convert_to_numpy(projected_visibility(dx, dy, disparity))[0])
    return np.stack(views, axis=-1)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("weights", nargs="?", help="weights of a full PWOC-3D (omit for the ground truth's row only)")
    parser.add_argument("--scenes", type=int, default=16, help="held-out scenes (default 16, all of them)")
    args = parser.parse_args()
    print(describe())
    source = dataset_split("synthetic", "val")
    evaluators = {"geometric, ground truth": OcclusionEvaluator()}
    predictor = None
    if args.weights:
        from pwoc3d_keras.inference.predictor import Predictor

        predictor = Predictor.from_file(args.weights)
        evaluators = {"network masks": OcclusionEvaluator(), "geometric, estimate": OcclusionEvaluator(),
                      **evaluators}
    for index in range(min(args.scenes, len(source))):
        sample = source[index]
        truth = sample[GT_OCCLUSION]
        evaluators["geometric, ground truth"].update(truth, geometric_visibility(sample[GT_SCENE_FLOW]))
        if predictor is not None:
            prediction = predictor.predict_batch([sample])[0]
            evaluators["network masks"].update(truth, prediction[PRED_OCCLUSION])
            evaluators["geometric, estimate"].update(truth, geometric_visibility(prediction[PRED_SCENE_FLOW]))
    print(format_occlusion_table({name: evaluator.results() for name, evaluator in evaluators.items()}))


if __name__ == "__main__":
    main()
