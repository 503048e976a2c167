"""Tests of the procedural stereo scene flow dataset.

The ground truth is checked against independent references: OpenCV warping of
the rendered images, the plane equation and the ego-motion pose evaluated
here, and the forward/backward round trip.
"""

import cv2
import numpy as np
import pytest

from pwoc3d_keras.contract import IMAGE_KEYS, SAMPLE_KEYS, TRAINING_KEYS
from pwoc3d_keras.data.synthetic import SyntheticScenes, SyntheticScenesOnDisk

HEIGHT, WIDTH = 128, 192
# A static rig, so that the background's flow and disparity change are known.
STATIC_RIG = {"ego_forward": (0.0, 0.0), "ego_sideways": 0.0, "ego_rotation": 0.0}


@pytest.fixture(scope="module")
def steady_samples():
    """Samples without illumination change, for the strict photometric checks."""
    dataset = SyntheticScenes(3, HEIGHT, WIDTH, seed=7, illumination_change=0.0)
    return [dataset[i] for i in range(len(dataset))]


def warp(image, x, y):
    """`image` sampled at float positions x, y (height, width): bilinear, border replicated."""
    x, y = x.astype(np.float32), y.astype(np.float32)
    return cv2.remap(image, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def warped_to_left_t0(sample):
    """right_t0, left_t1, right_t1 warped into left_t0's grid by the forward ground truth."""
    x, y = np.meshgrid(np.arange(WIDTH, dtype=np.float64), np.arange(HEIGHT, dtype=np.float64))
    u, v, d0, d1 = np.moveaxis(sample["scene_flow"], -1, 0)
    return [
        warp(sample["right_t0"], x - d0, y),
        warp(sample["left_t1"], x + u, y + v),
        warp(sample["right_t1"], x + u - d1, y + v),
    ]


def photometric_errors(sample):
    """Per target (right_t0, left_t1, right_t1): mean abs error on visible and on occluded pixels."""
    errors = []
    for channel, warped in enumerate(warped_to_left_t0(sample)):
        error = np.abs(warped - sample["left_t0"]).mean(axis=-1)
        visible = sample["occlusion"][..., channel] == 1
        errors.append((error[visible].mean(), error[~visible].mean()))
    return errors


def test_sample_has_the_documented_keys_shapes_and_ranges(steady_samples):
    sample = steady_samples[0]
    assert tuple(sample) == SAMPLE_KEYS
    channels = {"scene_flow": 4, "valid": 4, "scene_flow_backward": 4, "valid_backward": 4, "occlusion": 3}
    for key, array in sample.items():
        assert array.dtype == np.float32, key
        assert array.shape == (HEIGHT, WIDTH) + ((channels.get(key, 3),) if key != "object_map" else ()), key
    for key in ("left_t0", "right_t0", "left_t1", "right_t1"):
        assert 0.0 <= sample[key].min() and sample[key].max() <= 1.0
    assert np.all(sample["valid"] == 1) and np.all(sample["valid_backward"] == 1)
    assert set(np.unique(sample["occlusion"])) == {0.0, 1.0}


def test_warping_with_the_ground_truth_reproduces_left_t0_where_visible(steady_samples):
    for sample in steady_samples:
        for visible, occluded in photometric_errors(sample):
            assert visible < 0.03
            assert occluded > 2.0 * visible


def test_illumination_change_is_a_gain_and_bias_per_frame():
    lit = SyntheticScenes(2, HEIGHT, WIDTH, seed=7)
    steady = SyntheticScenes(2, HEIGHT, WIDTH, seed=7, illumination_change=0.0)
    illumination = lit.scene(1).illumination
    assert np.all(np.abs(illumination[1] - illumination[0]) > [1e-3, 1e-4])
    sample, reference = lit[1], steady[1]
    for key, time in (("left_t0", 0), ("right_t0", 0), ("left_t1", 1), ("right_t1", 1)):
        gain, bias = illumination[time]
        np.testing.assert_allclose(sample[key], np.clip(gain * reference[key] + bias, 0, 1), atol=1e-6, err_msg=key)
    np.testing.assert_array_equal(sample["scene_flow"], reference["scene_flow"])
    for visible, occluded in photometric_errors(sample):
        assert visible < 0.08
        assert occluded > visible


def test_occlusion_masks_mark_a_minority_of_pixels(steady_samples):
    visible = np.mean([sample["occlusion"].mean(axis=(0, 1)) for sample in steady_samples], axis=0)
    assert np.all(visible > 0.6) and np.all(visible < 0.99)


def test_background_ground_truth_follows_from_the_plane_and_the_ego_motion():
    dataset = SyntheticScenes(2, HEIGHT, WIDTH, seed=11)
    scene, sample = dataset.scene(1), dataset[1]
    camera = dataset.camera
    background = scene.surfaces[0]
    normal = np.cross(background.axes[0], background.axes[1])
    x, y = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    rays = np.stack([(x - camera["cx"]) / camera["focal"], (y - camera["cy"]) / camera["focal"], np.ones(x.shape)], -1)
    depth = (normal @ background.origin) / (rays @ normal)
    moved = (rays * depth[..., None]) @ scene.ego_motion.rotation.T + scene.ego_motion.translation
    x1 = camera["focal"] * moved[..., 0] / moved[..., 2] + camera["cx"]
    y1 = camera["focal"] * moved[..., 1] / moved[..., 2] + camera["cy"]
    fb = camera["focal"] * camera["baseline"]
    expected = np.stack([x1 - x, y1 - y, fb / depth, fb / moved[..., 2]], axis=-1)
    on_background = sample["object_map"] == 0
    assert on_background.mean() > 0.2
    np.testing.assert_allclose(sample["scene_flow"][on_background], expected[on_background], atol=1e-3)


@pytest.mark.parametrize("depth_change, approaching", [((-0.2, -0.1), True), ((0.05, 0.1), False)])
def test_objects_approaching_the_camera_grow_in_disparity(depth_change, approaching):
    options = dict(STATIC_RIG, object_depth_change=depth_change, object_rotation=0.0)
    sample = SyntheticScenes(1, HEIGHT, WIDTH, seed=5, **options)[0]
    d0, d1 = sample["scene_flow"][..., 2], sample["scene_flow"][..., 3]
    foreground = sample["object_map"] == 1
    assert foreground.mean() > 0.1
    assert np.all((d1 > d0)[foreground] == approaching)
    np.testing.assert_allclose(d1[~foreground], d0[~foreground], rtol=1e-5)


def test_disparities_and_flows_have_the_documented_ranges():
    sample = SyntheticScenes(1, 256, 512, seed=0)[0]
    flow = sample["scene_flow"]
    assert 2.0 < flow[..., 2:].min() and flow[..., 2:].max() < 60.0
    assert np.abs(flow[..., :2]).max() < 50.0


def test_backward_ground_truth_returns_forward_flow_to_its_start(steady_samples):
    for sample in steady_samples:
        x, y = np.meshgrid(np.arange(WIDTH, dtype=np.float64), np.arange(HEIGHT, dtype=np.float64))
        u, v, d0, d1 = np.moveaxis(sample["scene_flow"], -1, 0)
        back = warp(sample["scene_flow_backward"], x + u, y + v)
        visible = sample["occlusion"][..., 1] == 1
        round_trip = np.hypot(u + back[..., 0], v + back[..., 1])[visible]
        # Bilinear interpolation of the backward field is exact inside a
        # plane's interior (the flow of a plane is smooth) and wrong only on
        # the pixels next to an edge.
        assert np.median(round_trip) < 0.01
        assert np.mean(round_trip < 0.1) > 0.95
        assert np.median(np.abs(back[..., 2] - d1)[visible]) < 0.01
        assert np.median(np.abs(back[..., 3] - d0)[visible]) < 0.01


def test_samples_depend_only_on_seed_and_index():
    first, again = SyntheticScenes(3, 64, 96, seed=1)[2], SyntheticScenes(5, 64, 96, seed=1)[2]
    for key in first:
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
    other_index = SyntheticScenes(3, 64, 96, seed=1)[1]
    other_seed = SyntheticScenes(3, 64, 96, seed=2)[2]
    assert not np.array_equal(first["scene_flow"], other_index["scene_flow"])
    assert not np.array_equal(first["left_t0"], other_seed["left_t0"])


def _tile_contrasts(scene):
    """Per surface, the standard deviation of its texture tile's colours (the drawn contrast, before clipping)."""
    return np.array([surface.texture.tile.std(axis=(0, 1)).mean() for surface in scene.surfaces])


def test_a_contrast_range_gives_each_surface_its_own_contrast():
    contrasts = np.concatenate(
        [_tile_contrasts(SyntheticScenes(4, 64, 96, seed=5, texture_contrast=(0.05, 0.3)).scene(i)) for i in range(4)]
    )
    # Clipping to [0, 1] trims the widest tiles a little, hence the margin.
    assert contrasts.min() > 0.04 and contrasts.max() < 0.31
    assert contrasts.max() - contrasts.min() > 0.1
    fixed = _tile_contrasts(SyntheticScenes(1, 64, 96, seed=5, texture_contrast=0.2).scene(0))
    np.testing.assert_allclose(fixed, 0.2, atol=0.02)


def test_a_fixed_contrast_draws_nothing_so_the_scenes_stay_as_they_were():
    default, fixed = SyntheticScenes(1, 64, 96, seed=5).scene(0), SyntheticScenes(
        1, 64, 96, seed=5, texture_contrast=0.2).scene(0)
    assert len(default.surfaces) == len(fixed.surfaces)
    for a, b in zip(default.surfaces, fixed.surfaces):
        np.testing.assert_array_equal(a.origin, b.origin)
        assert a.texture.texel_size == b.texture.texel_size
    np.testing.assert_array_equal(default.illumination, fixed.illumination)


@pytest.mark.parametrize("height, width", [(64, 96), (130, 250)])
def test_any_image_size_works(height, width):
    dataset = SyntheticScenes(1, height, width, seed=3)
    sample = dataset[0]
    assert sample["left_t0"].shape == (height, width, 3)
    assert sample["scene_flow"].shape == (height, width, 4)
    assert dataset.camera == {"focal": 0.8 * width, "cx": (width - 1) / 2, "cy": (height - 1) / 2, "baseline": 0.54}
    assert np.all(np.isfinite(sample["scene_flow"])) and sample["scene_flow"][..., 2:].min() > 0


def test_names_and_indexing():
    dataset = SyntheticScenes(3, 64, 96)
    assert len(dataset) == 3
    assert dataset.names == ["synthetic_000000", "synthetic_000001", "synthetic_000002"]
    np.testing.assert_array_equal(dataset[-1]["left_t0"], dataset[2]["left_t0"])
    with pytest.raises(IndexError, match="3"):
        dataset[3]


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="32x96"):
        SyntheticScenes(1, 32, 96)
    with pytest.raises(ValueError, match="seed"):
        SyntheticScenes(1, seed=-1)
    with pytest.raises(ValueError, match="brightness"):
        SyntheticScenes(1, brightness=2.0)


def test_written_samples_read_back(tmp_path):
    dataset = SyntheticScenes(2, 64, 96, seed=4)
    dataset.write(tmp_path)
    stored = SyntheticScenes.from_directory(tmp_path)
    assert isinstance(stored, SyntheticScenesOnDisk)
    assert len(stored) == 2 and stored.names == dataset.names
    assert stored.camera == dataset.camera and stored.sample_keys == dataset.sample_keys
    for index in range(2):
        original, read = dataset[index], stored[index]
        assert tuple(read) == dataset.sample_keys
        for key in original:
            # 8-bit PNG rounds each colour to the nearest multiple of 1/255.
            atol = 0.5 / 255 + 1e-6 if key.startswith(("left", "right")) else 0.0
            np.testing.assert_allclose(read[key], original[key], atol=atol, rtol=0, err_msg=key)


def test_a_training_source_renders_only_its_keys_and_they_equal_the_full_samples():
    full = SyntheticScenes(2, 64, 96, seed=3)
    trimmed = SyntheticScenes(2, 64, 96, seed=3, sample_keys=TRAINING_KEYS)
    assert trimmed.sample_keys == TRAINING_KEYS and full.sample_keys == SAMPLE_KEYS
    for index in range(2):
        sample, reference = trimmed[index], full[index]
        assert tuple(sample) == TRAINING_KEYS
        for key in TRAINING_KEYS:
            np.testing.assert_array_equal(sample[key], reference[key], err_msg=key)


def test_bad_sample_keys_are_named_and_a_trimmed_source_is_not_written(tmp_path):
    with pytest.raises(ValueError, match="unknown keys \\['depth'\\]"):
        SyntheticScenes(1, 64, 96, sample_keys=IMAGE_KEYS + ("depth",))
    with pytest.raises(ValueError, match="lacks \\['right_t1'\\]"):
        SyntheticScenes(1, 64, 96, sample_keys=IMAGE_KEYS[:3])
    with pytest.raises(ValueError, match="leave out \\['scene_flow_backward', 'valid_backward', 'occlusion'\\]"):
        SyntheticScenes(1, 64, 96, sample_keys=TRAINING_KEYS).write(tmp_path)
    assert not list(tmp_path.iterdir())
