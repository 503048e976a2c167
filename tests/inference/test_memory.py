"""Tests of `pwoc3d_keras/inference/memory.py`: the peak estimate and the memory available."""

import pytest

from pwoc3d_keras.inference import memory

GIB = memory.GIB


@pytest.mark.parametrize("size, pixels", [((64, 64), 64 * 64), ((375, 1242), 384 * 1216),
                                         ((160, 96), 128 * 128), ((4000, 6000), 3968 * 6016)])
def test_network_pixels_are_those_of_the_size_rounded_to_multiples_of_64(size, pixels):
    assert memory.network_pixels(*size) == pixels


def test_the_estimate_is_the_runtime_plus_frame_and_network_pixels_and_the_need_at_least_the_frames_part():
    from small_networks import small_model

    model = small_model("full")
    fixed, per_pixel, per_input = memory.fixed_bytes(model), memory.bytes_per_pixel(model), memory.INPUT_BYTES_PER_PIXEL
    assert fixed > 4 * model.count_params()
    frame = 375 * 1242 * per_input + 384 * 1216 * per_pixel
    assert memory.estimate_peak_bytes(model, 375, 1242) == fixed + frame
    assert memory.estimate_peak_bytes(model, 375, 1242, batch_size=3) == fixed + 3 * frame
    # Run at half the size: the network's part shrinks, the frame's own does not.
    assert memory.estimate_peak_bytes(model, 375, 1242, run_size=(188, 621)) == (
        fixed + 375 * 1242 * per_input + 192 * 640 * per_pixel)
    # A process holding the runtime needs the rest of the peak; one holding more, the frame's part at least.
    assert memory.needed_bytes(model, 375, 1242, 1, resident=fixed) == frame
    assert memory.needed_bytes(model, 375, 1242, 1, resident=fixed // 2) == fixed - fixed // 2 + frame
    assert memory.needed_bytes(model, 375, 1242, 1, resident=10 * fixed) == frame


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_available_is_the_system_s_unless_a_cgroup_allows_less(tmp_path):
    proc, cgroup = tmp_path / "proc", tmp_path / "cgroup"
    _write(proc / "meminfo", f"MemTotal: {24 * 2**20} kB\nMemFree: 1 kB\nMemAvailable: {8 * 2**20} kB\n")
    assert memory.available_bytes(proc, cgroup) == 8 * GIB
    # cgroup v2 without a limit.
    _write(cgroup / "memory.max", "max\n")
    _write(cgroup / "memory.current", f"{GIB}\n")
    assert memory.available_bytes(proc, cgroup) == 8 * GIB
    # A 4 GiB container of which 1 GiB is used.
    _write(cgroup / "memory.max", f"{4 * GIB}\n")
    assert memory.available_bytes(proc, cgroup) == 3 * GIB


def test_a_cgroup_v1_limit_counts_too(tmp_path):
    proc, cgroup = tmp_path / "proc", tmp_path / "cgroup"
    _write(proc / "meminfo", f"MemAvailable: {8 * 2**20} kB\n")
    _write(cgroup / "memory" / "memory.limit_in_bytes", f"{2 * GIB}\n")
    _write(cgroup / "memory" / "memory.usage_in_bytes", f"{GIB // 2}\n")
    assert memory.available_bytes(proc, cgroup) == GIB + GIB // 2
    # v1 says "no limit" with a number near 2**63.
    _write(cgroup / "memory" / "memory.limit_in_bytes", f"{2**63 - 4096}\n")
    assert memory.available_bytes(proc, cgroup) == 8 * GIB


def test_nothing_readable_means_unknown(tmp_path):
    assert memory.available_bytes(tmp_path / "proc", tmp_path / "cgroup") is None
