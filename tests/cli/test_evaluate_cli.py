"""`pwoc3d evaluate`: scores weights on a split and prints the table."""

import pytest

from pwoc3d_keras.cli import main
from small_networks import small_model


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "basic.weights.h5"
    small_model("basic").save_weights(path)
    return str(path)


def test_synthetic_split_prints_a_table(weights, capsys):
    assert main(["evaluate", weights, "--dataset", "synthetic", "--limit", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "(2 frames)" in lines[0]
    header = lines[-4].split()
    assert header[:3] == ["method", "EPE", "D1"] and "SF-bg" in " ".join(header)
    assert lines[-2].startswith("PWOC-3D") and lines[-1].startswith("zero motion")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["missing.weights.h5", "--dataset", "synthetic"], "missing.weights.h5"),
        (["{weights}", "--dataset", "kitti", "--data-root", "/nonexistent/kitti"], "/nonexistent/kitti"),
        (["{weights}", "--dataset", "kitti"], "needs its folder"),
    ],
)
def test_bad_input_exits_2(weights, capsys, argv, message):
    assert main(["evaluate", *(a.format(weights=weights) for a in argv)]) == 2
    assert message in capsys.readouterr().err
