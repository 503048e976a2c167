"""Tests of `pwoc3d_keras/inference/inputs.py` on tiny trees written with OpenCV."""

import cv2
import numpy as np
import pytest

from pwoc3d_keras.errors import FormatError, PWOC3DError
from pwoc3d_keras.inference import check_samples, discover_samples, read_sample
from pwoc3d_keras.inference.inputs import sequence_collection_samples


def _image(path, height=64, width=80, value=0):
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.full((height, width, 3), value, np.uint8)
    image[0, 0] = (10, 20, 30)  # BGR on disk
    assert cv2.imwrite(str(path), image)
    return path


def _kitti_tree(folder, frames):
    for frame in frames:
        for side in ("image_2", "image_3"):
            for time in ("10", "11"):
                _image(folder / side / f"{frame:06d}_{time}.png")


def test_four_files_are_one_sample_named_after_left_t0(tmp_path):
    paths = [_image(tmp_path / f"{name}.png") for name in ("left", "right", "left_next", "right_next")]
    (sample,) = discover_samples(paths)
    assert sample.name == "left"
    assert list(sample.paths.values()) == paths
    images = read_sample(sample)
    assert images["left_t0"].shape == (64, 80, 3)
    np.testing.assert_allclose(images["left_t0"][0, 0], np.array([30, 20, 10]) / 255.0, rtol=1e-6)


def test_kitti_folder_pairs_10_with_11_and_ignores_other_frames(tmp_path):
    _kitti_tree(tmp_path, [3, 1])
    _image(tmp_path / "image_2" / "000001_09.png")
    samples = discover_samples([tmp_path])
    assert [s.name for s in samples] == ["000001_10", "000003_10"]
    assert samples[0].paths["right_t1"] == tmp_path / "image_3" / "000001_11.png"


def test_kitti_root_with_one_split_is_accepted_and_with_both_refused(tmp_path):
    _kitti_tree(tmp_path / "testing", [0])
    assert [s.name for s in discover_samples([tmp_path])] == ["000000_10"]
    _kitti_tree(tmp_path / "training", [0])
    with pytest.raises(PWOC3DError, match="both KITTI splits"):
        discover_samples([tmp_path])


def test_kitti_frame_without_its_partner_is_named(tmp_path):
    _kitti_tree(tmp_path, [0])
    (tmp_path / "image_3" / "000000_11.png").unlink()
    with pytest.raises(PWOC3DError, match=r"000000_10 is incomplete.*image_3/000000_11\.png"):
        discover_samples([tmp_path])


@pytest.mark.parametrize("link, why", [
    ("000000_11.png", "is a symlink loop"),
    ("nowhere.png", "is a symlink to nowhere.png, which does not exist"),
])
def test_a_kitti_frame_that_is_a_bad_symlink_is_named_as_one(tmp_path, link, why):
    _kitti_tree(tmp_path, [0])
    frame = tmp_path / "image_3" / "000000_11.png"
    frame.unlink()
    frame.symlink_to(link)
    with pytest.raises(PWOC3DError, match=f"000000_10 is incomplete: {frame} {why}"):
        discover_samples([tmp_path])


@pytest.mark.parametrize("loop", [["frame2.png"], ["frame2b.png", "frame2.png"]])
def test_a_sequence_frame_in_a_symlink_loop_is_named_not_dropped(tmp_path, loop):
    for name in ("frame1.png", "frame3.png"):
        _image(tmp_path / "left" / name)
        _image(tmp_path / "right" / name)
    _image(tmp_path / "right" / "frame2.png")
    # frame2.png -> frame2.png, or frame2.png -> frame2b.png -> frame2.png.
    names = ["frame2.png", *loop]
    for name, target in zip(names, names[1:]):
        (tmp_path / "left" / name).symlink_to(target)
    with pytest.raises(PWOC3DError, match=r"frame frame2b?\.png cannot be read: .* is a symlink loop"):
        discover_samples([tmp_path])


def test_sequence_pairs_consecutive_frames_in_natural_order(tmp_path):
    for name in ("frame10.png", "frame2.png", "frame1.png"):
        _image(tmp_path / "left" / name)
        _image(tmp_path / "right" / name)
    samples = discover_samples([tmp_path])
    assert [s.name for s in samples] == ["frame1", "frame2"]
    assert samples[1].paths["left_t0"] == tmp_path / "left" / "frame2.png"
    assert samples[1].paths["right_t1"] == tmp_path / "right" / "frame10.png"


def test_sequence_with_unequal_sides_names_the_odd_frames(tmp_path):
    for name in ("a.png", "b.png"):
        _image(tmp_path / "left" / name)
    _image(tmp_path / "right" / "a.png")
    with pytest.raises(PWOC3DError, match=r"only in left/: \['b.png'\]"):
        discover_samples([tmp_path])


def test_kitti_raw_drive_pairs_image_02_with_image_03_from_their_data_folders(tmp_path):
    for side in ("image_02", "image_03"):
        for frame in range(3):
            _image(tmp_path / side / "data" / f"{frame:010d}.png")
    (tmp_path / "oxts").mkdir()
    samples = discover_samples([tmp_path])
    assert [s.name for s in samples] == ["0000000000", "0000000001"]
    assert samples[1].paths["left_t0"] == tmp_path / "image_02" / "data" / "0000000001.png"
    assert samples[1].paths["right_t1"] == tmp_path / "image_03" / "data" / "0000000002.png"
    (tmp_path / "image_03" / "data" / "0000000002.png").unlink()
    with pytest.raises(PWOC3DError, match=r"only in image_02/data/: \['0000000002.png'\]"):
        discover_samples([tmp_path])


def test_a_folder_of_sequences_yields_every_sequence_s_samples_named_by_folder(tmp_path):
    for drive in ("drive10", "drive2"):
        for name in ("0.png", "1.png", "2.png"):
            _image(tmp_path / drive / "left" / name)
            _image(tmp_path / drive / "right" / name)
    (tmp_path / "notes").mkdir()
    samples = sequence_collection_samples(tmp_path)
    assert [s.name for s in samples] == ["drive2/0", "drive2/1", "drive10/0", "drive10/1"]
    assert samples[2].paths["left_t1"] == tmp_path / "drive10" / "left" / "1.png"
    # One sequence is a collection of itself.
    assert [s.name for s in sequence_collection_samples(tmp_path / "drive2")] == ["0", "1"]
    with pytest.raises(PWOC3DError, match="no stereo sequence"):
        sequence_collection_samples(tmp_path / "notes")
    with pytest.raises(FileNotFoundError, match="absent"):
        sequence_collection_samples(tmp_path / "absent")


@pytest.mark.parametrize("count", [2, 5])
def test_wrong_number_of_files_is_refused(tmp_path, count):
    paths = [_image(tmp_path / f"{i}.png") for i in range(count)]
    with pytest.raises(PWOC3DError, match=f"got {count} path"):
        discover_samples(paths)


def test_missing_path_and_unknown_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing"):
        discover_samples([tmp_path / "nothing"])
    with pytest.raises(PWOC3DError, match="no known layout"):
        discover_samples([tmp_path])


def test_check_samples_returns_sizes(tmp_path):
    paths = [_image(tmp_path / f"{i}.png", 70, 90) for i in range(4)]
    assert check_samples(discover_samples(paths)) == [(70, 90)]


def test_check_samples_names_a_file_that_is_no_image(tmp_path):
    paths = [_image(tmp_path / f"{i}.png") for i in range(4)]
    paths[2].write_text("not a picture")
    with pytest.raises(FormatError, match="2.png"):
        check_samples(discover_samples(paths))


def test_check_samples_names_files_and_shapes_that_differ(tmp_path):
    paths = [_image(tmp_path / f"{i}.png") for i in range(3)] + [_image(tmp_path / "3.png", 64, 96)]
    with pytest.raises(PWOC3DError, match=r"differ in size.*right_t1 \S*3\.png \(64, 96\)"):
        check_samples(discover_samples(paths))


def test_check_samples_refuses_images_below_64_pixels(tmp_path):
    paths = [_image(tmp_path / f"{i}.png", 63, 80) for i in range(4)]
    with pytest.raises(PWOC3DError, match="63x80"):
        check_samples(discover_samples(paths))
