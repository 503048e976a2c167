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
from pwoc3d_keras.constants import ESTIMATE_SCALE  # noqa: E402
from pwoc3d_keras.contract import GT_OCCLUSION, GT_SCENE_FLOW, IMAGE_KEYS, PRED_OCCLUSION, PRED_SCENE_FLOW  # noqa: E402
from pwoc3d_keras.evaluation.occlusion import OcclusionEvaluator, format_occlusion_table  # noqa: E402
from pwoc3d_keras.training.self_supervised import SelfSupervisedLoss  # noqa: E402
from pwoc3d_keras.training.sources import dataset_split  # noqa: E402


def geometric_visibility(sample, scene_flow):
    """(height, width, 3) visibility in OCCLUSION_VIEWS of a (height, width, 4) scene flow in pixels.

    The loss's own computation (`SelfSupervisedLoss.view_errors` at the input size).
    """
    images = {key: ops.convert_to_tensor(sample[key][None]) for key in IMAGE_KEYS}
    estimate = ops.convert_to_tensor(scene_flow[None] / ESTIMATE_SCALE)
    _, visibilities = SelfSupervisedLoss().view_errors(images, estimate, level=0)
    return np.stack([ops.convert_to_numpy(visible)[0] for visible in visibilities], axis=-1)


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
        evaluators["geometric, ground truth"].update(truth, geometric_visibility(sample, sample[GT_SCENE_FLOW]))
        if predictor is not None:
            prediction = predictor.predict_batch([sample])[0]
            evaluators["network masks"].update(truth, prediction[PRED_OCCLUSION])
            evaluators["geometric, estimate"].update(truth, geometric_visibility(sample, prediction[PRED_SCENE_FLOW]))
    print(format_occlusion_table({name: evaluator.results() for name, evaluator in evaluators.items()}))


if __name__ == "__main__":
    main()
