import numpy as np
import pytest
import tree_builders as tb

from pwoc3d_keras.contract import IMAGE_KEYS
from pwoc3d_keras.data.flyingthings3d import (
    LEFT_OUT_SEQUENCES,
    FlyingThings3D,
    split_samples,
    split_sequences,
)
from pwoc3d_keras.errors import FormatError

HEIGHT, WIDTH = 8, 12
FRAMES = range(6, 16)
GROUND_TRUTH_KEYS = ("scene_flow", "valid", "scene_flow_backward", "valid_backward")


def _build_sequence(root, letter, n, rng):
    """Write frames 6..15 of one TRAIN sequence; return {(kind, frame): stored array}."""
    sequence = f"TRAIN/{letter}/{n:04d}"
    stored = {}
    for frame in FRAMES:
        name = f"{frame:04d}"
        for pass_name in ("finalpass", "cleanpass"):
            for camera in ("left", "right"):
                path = root / f"frames_{pass_name}" / sequence / camera / f"{name}.png"
                stored[pass_name, camera, frame] = tb.write_rgb_png(path, rng.random((HEIGHT, WIDTH, 3)))
        stored["disparity", frame] = rng.uniform(1, 50, (HEIGHT, WIDTH)).astype(np.float32)
        tb.write_pfm_bytes(root / "disparity" / sequence / "left" / f"{name}.pfm", stored["disparity", frame])
        for direction in ("future", "past"):
            change = rng.uniform(-5, 5, (HEIGHT, WIDTH)).astype(np.float32)
            flow = rng.uniform(-30, 30, (HEIGHT, WIDTH, 3)).astype(np.float32)
            stored["change", direction, frame], stored["flow", direction, frame] = change, flow
            change_folder = root / "disparity_change" / sequence / f"into_{direction}" / "left"
            tb.write_pfm_bytes(change_folder / f"{name}.pfm", change)
            flow_name = f"OpticalFlowInto{direction.capitalize()}_{name}_L.pfm"
            tb.write_pfm_bytes(root / "optical_flow" / sequence / f"into_{direction}" / "left" / flow_name, flow)
    return stored


@pytest.fixture(scope="module")
def ft3d_tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("ft3d")
    return root, _build_sequence(root, "B", 1, np.random.default_rng(0))


def test_split_leaves_out_the_authors_sequences():
    for split in ("train", "val", "all"):
        pairs = set(split_sequences(split))
        assert not pairs & {(letter, n) for letter, ns in LEFT_OUT_SEQUENCES.items() for n in ns}
    # The authors' counts: 730, 741, 742 kept sequences of A, B, C.
    assert len(split_sequences("all")) == 730 + 741 + 742


def test_last_fifty_kept_sequences_of_each_letter_validate():
    val = split_sequences("val")
    train = split_sequences("train")
    assert set(train) | set(val) == set(split_sequences("all")) and not set(train) & set(val)
    for letter in "ABC":
        kept = [n for n in range(750) if n not in LEFT_OUT_SEQUENCES[letter]]
        assert [n for l, n in val if l == letter] == kept[-50:]
        assert [n for l, n in train if l == letter] == kept[:-50]
    # A 728 is left out, so A's validation reaches down to 699.
    assert [n for l, n in val if l == "A"][:2] == [699, 700]


def test_samples_are_frames_6_to_14_of_each_sequence():
    samples = split_samples("val")
    assert len(samples) == 150 * 9
    assert samples[:9] == [("A", 699, frame) for frame in range(6, 15)]


def test_sequences_restrict_the_split():
    assert split_samples("train", [("A", 0), ("A", 749)]) == [("A", 0, frame) for frame in range(6, 15)]
    with pytest.raises(ValueError, match="val"):
        split_samples("val", [("A", 0)])


def test_sample_wires_forward_and_backward_ground_truth(ft3d_tree):
    root, stored = ft3d_tree
    dataset = FlyingThings3D(root, "train", sequences=[("B", 1)])
    assert len(dataset) == 9 and dataset.names[0] == "B/0001/0006" and dataset.names[-1] == "B/0001/0014"
    assert dataset.sample_keys == IMAGE_KEYS + GROUND_TRUTH_KEYS
    frame = 9
    sample = dataset[frame - 6]
    assert set(sample) == set(dataset.sample_keys)
    for key, camera, time in (("left_t0", "left", frame), ("right_t0", "right", frame),
                              ("left_t1", "left", frame + 1), ("right_t1", "right", frame + 1)):
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 3)
        np.testing.assert_allclose(sample[key], stored["finalpass", camera, time], atol=1e-6)
    for key, direction, time in (("scene_flow", "future", frame), ("scene_flow_backward", "past", frame + 1)):
        d0 = stored["disparity", time]
        want = np.stack([*np.moveaxis(stored["flow", direction, time][..., :2], -1, 0),
                         d0, d0 + stored["change", direction, time]], axis=-1)
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 4)
        np.testing.assert_allclose(sample[key], want, rtol=1e-6)
    for key in ("valid", "valid_backward"):
        assert sample[key].dtype == np.float32 and sample[key].shape == (HEIGHT, WIDTH, 4)
        np.testing.assert_array_equal(sample[key], 1)


def test_clean_pass_images(ft3d_tree):
    root, stored = ft3d_tree
    sample = FlyingThings3D(root, "train", pass_name="cleanpass", sequences=[("B", 1)])[0]
    np.testing.assert_allclose(sample["right_t1"], stored["cleanpass", "right", 7], atol=1e-6)


def test_non_finite_values_are_invalid_and_zero(tmp_path):
    stored = _build_sequence(tmp_path, "C", 0, np.random.default_rng(1))
    flow = stored["flow", "future", 6]
    flow[0, 0, 1] = np.nan
    tb.write_pfm_bytes(tmp_path / "optical_flow/TRAIN/C/0000/into_future/left/OpticalFlowIntoFuture_0006_L.pfm", flow)
    change = stored["change", "future", 6]
    change[1, 2] = np.inf
    tb.write_pfm_bytes(tmp_path / "disparity_change/TRAIN/C/0000/into_future/left/0006.pfm", change)
    sample = FlyingThings3D(tmp_path, "train", sequences=[("C", 0)])[0]
    want_valid = np.ones((HEIGHT, WIDTH, 4), np.float32)
    want_valid[0, 0, :2] = 0
    want_valid[1, 2, 3] = 0
    np.testing.assert_array_equal(sample["valid"], want_valid)
    assert np.all(sample["scene_flow"][want_valid == 0] == 0)
    assert np.all(np.isfinite(sample["scene_flow"]))


def test_missing_sequence_is_named(ft3d_tree):
    root, _ = ft3d_tree
    with pytest.raises(FileNotFoundError, match="TRAIN/B/0002/left"):
        FlyingThings3D(root, "train", sequences=[("B", 1), ("B", 2)])


def test_missing_file_is_named(tmp_path):
    _build_sequence(tmp_path, "C", 0, np.random.default_rng(2))
    missing = tmp_path / "disparity/TRAIN/C/0000/left/0008.pfm"
    missing.unlink()
    dataset = FlyingThings3D(tmp_path, "train", sequences=[("C", 0)])
    with pytest.raises(FileNotFoundError, match=str(missing)):
        dataset[1]


def test_malformed_file_is_named(tmp_path):
    _build_sequence(tmp_path, "C", 0, np.random.default_rng(3))
    bad = tmp_path / "disparity_change/TRAIN/C/0000/into_past/left/0007.pfm"
    bad.write_bytes(b"Pf\n12 8\n-1.0\n" + b"\0" * 10)
    with pytest.raises(FormatError, match=str(bad)):
        FlyingThings3D(tmp_path, "train", sequences=[("C", 0)])[0]


def test_unknown_options_are_rejected(ft3d_tree):
    with pytest.raises(ValueError):
        FlyingThings3D(ft3d_tree[0], "test")
    with pytest.raises(ValueError):
        FlyingThings3D(ft3d_tree[0], pass_name="final")
