import numpy as np
import pytest
import tree_builders as tb

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.spring import Spring, split_scenes
from pwoc3d_keras.errors import FormatError

HEIGHT, WIDTH = 8, 12
FRAMES = (1, 2, 3)
TRAIN_SCENES = ("0001", "0002", "0003", "0004")
GROUND_TRUTH_KEYS = ("scene_flow", "valid", "scene_flow_backward", "valid_backward")


def _build_scene(folder, scene, rng, with_ground_truth=True):
    """Write frames 1..3 of one scene; return {(kind, frame): stored array}."""
    stored = {}
    for frame in FRAMES:
        for camera in ("left", "right"):
            path = folder / scene / f"frame_{camera}" / f"frame_{camera}_{frame:04d}.png"
            stored[camera, frame] = tb.write_rgb_png(path, rng.random((HEIGHT, WIDTH, 3)))
        if not with_ground_truth:
            continue
        for kind in ("disp1_left", "disp2_FW_left", "disp2_BW_left"):
            stored[kind, frame] = rng.uniform(1, 40, (2 * HEIGHT, 2 * WIDTH))
            tb.write_spring_h5(folder / scene / kind / f"{kind}_{frame:04d}.dsp5", "disparity", stored[kind, frame])
        for kind in ("flow_FW_left", "flow_BW_left"):
            stored[kind, frame] = rng.uniform(-20, 20, (2 * HEIGHT, 2 * WIDTH, 2))
            tb.write_spring_h5(folder / scene / kind / f"{kind}_{frame:04d}.flo5", "flow", stored[kind, frame])
    return stored


@pytest.fixture(scope="module")
def spring_tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("spring_root")
    rng = np.random.default_rng(0)
    stored = {scene: _build_scene(root / "spring" / "train", scene, rng) for scene in TRAIN_SCENES}
    stored["test"] = _build_scene(root / "spring" / "test", "0005", rng, with_ground_truth=False)
    return root, stored


def _expected(stored, flow_kind, disp2_kind, frame):
    flow = stored[flow_kind, frame][::2, ::2]
    d0 = stored["disp1_left", frame][::2, ::2]
    d1 = stored[disp2_kind, frame][::2, ::2]
    return np.stack([flow[..., 0], flow[..., 1], d0, d1], axis=-1)


def test_every_fourth_sorted_scene_validates():
    names = [f"{n:04d}" for n in range(47, 0, -1)]
    val = split_scenes(names, "val")
    assert val == [f"{n:04d}" for n in range(4, 48, 4)]
    train = split_scenes(names, "train")
    assert train == sorted(set(names) - set(val))
    assert split_scenes(names, "all") == sorted(names)


@pytest.mark.parametrize("split, scenes", [("train", ["0001", "0002", "0003"]), ("val", ["0004"]),
                                           ("all", list(TRAIN_SCENES)), ("test", ["0005"])])
def test_names_follow_the_split(spring_tree, split, scenes):
    dataset = Spring(spring_tree[0], split)
    assert dataset.names == [f"{scene}/{frame:04d}" for scene in scenes for frame in (1, 2)]
    assert len(dataset) == 2 * len(scenes)


def test_scenes_override_the_split(spring_tree):
    assert Spring(spring_tree[0], "val", scenes=["0002"]).names == ["0002/0001", "0002/0002"]


def test_sample_subsamples_and_wires_both_directions(spring_tree):
    root, stored = spring_tree
    dataset = Spring(root, "val")
    assert dataset.sample_keys == IMAGE_KEYS + GROUND_TRUTH_KEYS
    sample = dataset[1]
    scene = stored["0004"]
    assert set(sample) == set(dataset.sample_keys)
    for key, camera, frame in (("left_t0", "left", 2), ("right_t0", "right", 2),
                               ("left_t1", "left", 3), ("right_t1", "right", 3)):
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 3)
        np.testing.assert_allclose(sample[key], scene[camera, frame], atol=1e-6)
    for key in GROUND_TRUTH_KEYS:
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 4)
    np.testing.assert_allclose(sample["scene_flow"], _expected(scene, "flow_FW_left", "disp2_FW_left", 2), rtol=1e-6)
    np.testing.assert_allclose(sample["scene_flow_backward"],
                               _expected(scene, "flow_BW_left", "disp2_BW_left", 3), rtol=1e-6)
    np.testing.assert_array_equal(sample["valid"], 1)
    np.testing.assert_array_equal(sample["valid_backward"], 1)


def test_test_sample_carries_only_images(spring_tree):
    root, stored = spring_tree
    dataset = Spring(root, "test")
    assert dataset.sample_keys == IMAGE_KEYS
    sample = dataset[0]
    assert set(sample) == set(IMAGE_KEYS)
    np.testing.assert_allclose(sample["right_t1"], stored["test"]["right", 2], atol=1e-6)


def test_non_finite_values_are_invalid_and_zero(tmp_path):
    folder = tmp_path / "spring" / "train"
    stored = _build_scene(folder, "0001", np.random.default_rng(1))
    flow = stored["flow_FW_left", 1]
    flow[2, 4, 0] = np.nan
    tb.write_spring_h5(folder / "0001/flow_FW_left/flow_FW_left_0001.flo5", "flow", flow)
    disparity = stored["disp2_FW_left", 1]
    disparity[4, 6] = np.inf
    disparity[5, 6] = np.nan  # an odd row: dropped by the subsampling, so it must not matter
    tb.write_spring_h5(folder / "0001/disp2_FW_left/disp2_FW_left_0001.dsp5", "disparity", disparity)
    sample = Spring(tmp_path, "all")[0]
    want_valid = np.ones((HEIGHT, WIDTH, 4), np.float32)
    want_valid[1, 2, :2] = 0
    want_valid[2, 3, 3] = 0
    np.testing.assert_array_equal(sample["valid"], want_valid)
    assert np.all(sample["scene_flow"][want_valid == 0] == 0)
    assert np.all(np.isfinite(sample["scene_flow"]))


def test_missing_folder_is_named(tmp_path):
    _build_scene(tmp_path / "spring" / "train", "0001", np.random.default_rng(2), with_ground_truth=False)
    with pytest.raises(FileNotFoundError, match="disp1_left"):
        Spring(tmp_path, "all")
    with pytest.raises(FileNotFoundError, match="spring"):
        Spring(tmp_path / "elsewhere", "train")


def test_missing_file_is_named(tmp_path):
    folder = tmp_path / "spring" / "train"
    _build_scene(folder, "0001", np.random.default_rng(3))
    missing = folder / "0001/flow_BW_left/flow_BW_left_0002.flo5"
    missing.unlink()
    with pytest.raises(FileNotFoundError, match=str(missing)):
        Spring(tmp_path, "all")[0]


def test_malformed_file_is_named(tmp_path):
    folder = tmp_path / "spring" / "train"
    _build_scene(folder, "0001", np.random.default_rng(4))
    bad = folder / "0001/disp1_left/disp1_left_0001.dsp5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(FormatError, match=str(bad)):
        Spring(tmp_path, "all")[0]


def test_ground_truth_not_twice_the_image_size_is_named(tmp_path):
    folder = tmp_path / "spring" / "train"
    _build_scene(folder, "0001", np.random.default_rng(5))
    small = folder / "0001/disp2_BW_left/disp2_BW_left_0002.dsp5"
    tb.write_spring_h5(small, "disparity", np.ones((HEIGHT, WIDTH)))
    with pytest.raises(FormatError, match=str(small)):
        Spring(tmp_path, "all")[0]


@pytest.mark.parametrize("kwargs", [{"split": "validation"}, {"camera": "right"}])
def test_unknown_options_are_rejected(spring_tree, kwargs):
    with pytest.raises(ValueError):
        Spring(spring_tree[0], **kwargs)
