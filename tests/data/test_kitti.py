import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.kitti import KITTI_VALIDATION_SCENES, KittiSceneFlow
from pwoc3d_keras.errors import FormatError
import tree_builders as tb

HEIGHT, WIDTH = 8, 12
SCENES = (0, 95)
GROUND_TRUTH_KEYS = ("scene_flow", "valid", "object_map")


def _build_scene(folder, scene, rng, with_ground_truth):
    """Write one scene; return the values a reader must give back."""
    expected = {}
    for key, camera, time in (("left_t0", 2, 10), ("right_t0", 3, 10), ("left_t1", 2, 11), ("right_t1", 3, 11)):
        path = folder / f"image_{camera}" / f"{scene:06d}_{time}.png"
        expected[key] = tb.write_rgb_png(path, rng.random((HEIGHT, WIDTH, 3)))
    if not with_ground_truth:
        return expected
    name = f"{scene:06d}_10.png"
    for kind in ("occ", "noc"):
        flow = rng.integers(-64 * 20, 64 * 20, (HEIGHT, WIDTH, 2)) / 64
        flow_valid = rng.random((HEIGHT, WIDTH)) > 0.3
        d0 = rng.integers(0, 256 * 50, (HEIGHT, WIDTH)) / 256
        d1 = rng.integers(0, 256 * 50, (HEIGHT, WIDTH)) / 256
        d0[0, 0] = d1[1, 1] = 0
        tb.write_kitti_flow_png(folder / f"flow_{kind}" / name, flow, flow_valid)
        tb.write_kitti_disparity_png(folder / f"disp_{kind}_0" / name, d0)
        tb.write_kitti_disparity_png(folder / f"disp_{kind}_1" / name, d1)
        valid = np.stack([flow_valid, flow_valid, d0 > 0, d1 > 0], axis=-1)
        scene_flow = np.where(valid, np.concatenate([flow, d0[..., None], d1[..., None]], axis=-1), 0)
        expected[kind] = {"scene_flow": scene_flow, "valid": valid}
    labels = rng.integers(0, 4, (HEIGHT, WIDTH))
    tb.write_gray_png(folder / "obj_map" / name, labels)
    expected["object_map"] = labels > 0
    return expected


@pytest.fixture(scope="module")
def kitti_tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti")
    rng = np.random.default_rng(0)
    expected = {scene: _build_scene(root / "training", scene, rng, True) for scene in SCENES}
    expected["test"] = _build_scene(root / "testing", 0, rng, False)
    return root, expected


def test_split_membership():
    assert KITTI_VALIDATION_SCENES == (95, 159, 175, 37, 74, 93, 174, 40, 133, 131,
                                       150, 163, 39, 136, 169, 61, 197, 87, 32, 51)


@pytest.mark.parametrize("split, scenes", [
    ("train", sorted(set(range(200)) - set(KITTI_VALIDATION_SCENES))),
    ("val", list(KITTI_VALIDATION_SCENES)),
    ("all", list(range(200))),
    ("test", list(range(200))),
])
def test_names_follow_the_split(kitti_tree, split, scenes):
    dataset = KittiSceneFlow(kitti_tree[0], split)
    assert len(dataset) == len(scenes)
    assert dataset.names == [f"{scene:06d}_10" for scene in scenes]


@pytest.mark.parametrize("ground_truth", ["occ", "noc"])
def test_training_sample_matches_the_files(kitti_tree, ground_truth):
    root, expected = kitti_tree
    dataset = KittiSceneFlow(root, "val", ground_truth=ground_truth)
    assert dataset.sample_keys == IMAGE_KEYS + GROUND_TRUTH_KEYS
    sample = dataset[0]
    want = expected[95]
    assert set(sample) == set(dataset.sample_keys)
    for key in IMAGE_KEYS:
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 3)
        np.testing.assert_allclose(sample[key], want[key], atol=1e-6)
    for key in ("scene_flow", "valid"):
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 4)
        np.testing.assert_array_equal(sample[key], want[ground_truth][key])
    assert sample["object_map"].dtype == np.float32 and sample["object_map"].shape == (HEIGHT, WIDTH)
    np.testing.assert_array_equal(sample["object_map"], want["object_map"])


def test_train_split_starts_at_scene_zero(kitti_tree):
    root, expected = kitti_tree
    sample = KittiSceneFlow(root, "train")[0]
    np.testing.assert_allclose(sample["left_t1"], expected[0]["left_t1"], atol=1e-6)


def test_test_sample_carries_only_images(kitti_tree):
    root, expected = kitti_tree
    dataset = KittiSceneFlow(root, "test")
    sample = dataset[0]
    assert dataset.sample_keys == IMAGE_KEYS
    assert set(sample) == set(IMAGE_KEYS)
    np.testing.assert_allclose(sample["right_t1"], expected["test"]["right_t1"], atol=1e-6)


def test_missing_folder_is_named(tmp_path):
    (tmp_path / "training" / "image_2").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="image_3"):
        KittiSceneFlow(tmp_path, "train")


def test_missing_file_is_named(kitti_tree):
    root, _ = kitti_tree
    dataset = KittiSceneFlow(root, "val")
    with pytest.raises(FileNotFoundError, match="000159_10.png"):
        dataset[1]


def test_malformed_object_map_is_named(tmp_path):
    _build_scene(tmp_path / "training", 95, np.random.default_rng(1), True)
    bad = tmp_path / "training" / "obj_map" / "000095_10.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(FormatError, match="000095_10.png"):
        KittiSceneFlow(tmp_path, "val")[0]


def test_mismatched_sizes_are_named(tmp_path):
    _build_scene(tmp_path / "training", 95, np.random.default_rng(2), True)
    small = tmp_path / "training" / "disp_occ_1" / "000095_10.png"
    tb.write_kitti_disparity_png(small, np.ones((HEIGHT - 1, WIDTH)))
    with pytest.raises(FormatError, match="disp_occ_1"):
        KittiSceneFlow(tmp_path, "val")[0]


@pytest.mark.parametrize("kwargs", [{"split": "validation"}, {"ground_truth": "all"}])
def test_unknown_options_are_rejected(kitti_tree, kwargs):
    with pytest.raises(ValueError):
        KittiSceneFlow(kitti_tree[0], **kwargs)
