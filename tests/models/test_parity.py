"""PWOC-3D loaded with `load_pwoc3d` reproduces the authors' outputs on the recipe fixture.

The recipe checkpoint (tests/models/recipe.py) makes every level warp by
pixels, so these comparisons also prove the warps are wired right: with the
warps replaced by the identity the same comparison misses by over 100x.
"""

import pytest

from pwoc3d_keras.contract import MULTISCALE_KEYS, PRED_SCENE_FLOW
from pwoc3d_keras.layers import SceneFlowWarp
from pwoc3d_keras.models import load_pwoc3d
from recipe import SCENES, VARIANTS, relative_error

pytestmark = [pytest.mark.multibackend, pytest.mark.large]

# The bound: max |difference| <= 1e-4 of the reference array's max |value|.
FIDELITY = 1e-4


def reference_errors(model, variant, scene, images, expected):
    """Array name -> relative error of the model's output against the reference.

    `{variant}_{scene}_prediction` is the scene flow in pixels; `..._level6` ...
    `_level2` are the multi-scale estimates (/20 units, level 2 refined).
    """
    outputs = model.predict(images, verbose=0)
    pairs = {f"{variant}_{scene}_prediction": outputs[PRED_SCENE_FLOW][0]}
    pairs.update({f"{variant}_{scene}_{key.replace('_', '')}": outputs[key][0] for key in MULTISCALE_KEYS})
    errors = {}
    for name, actual in pairs.items():
        assert actual.shape == expected[name].shape, name
        errors[name] = relative_error(actual, expected[name])
    return errors


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def loaded(request, recipe_model):
    variant = request.param
    return variant, recipe_model(variant)


@pytest.mark.parametrize("scene", SCENES)
def test_outputs_match_the_authors(loaded, scene, recipe_scenes, recipe_reference):
    variant, model = loaded
    assert model.pwoc3d_config.variant == VARIANTS[variant]
    errors = reference_errors(model, variant, scene, recipe_scenes[scene], recipe_reference)
    assert len(errors) == 6
    assert max(errors.values()) <= FIDELITY, errors


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_identity_warps_miss_the_reference_by_over_100x(monkeypatch, variant, recipe_checkpoint, recipe_scenes,
                                                        recipe_reference):
    monkeypatch.setattr(SceneFlowWarp, "call", lambda self, inputs: inputs[0])
    unwarped = load_pwoc3d(recipe_checkpoint(variant))
    scene = SCENES[0]
    errors = reference_errors(unwarped, variant, scene, recipe_scenes[scene], recipe_reference)
    for name in (f"{variant}_{scene}_prediction", f"{variant}_{scene}_level2"):
        assert errors[name] > 100 * FIDELITY, (name, errors[name])
