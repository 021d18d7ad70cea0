"""``python -m o2o_core.benchmarks.fps``: one JSON line with each backend's time, the ratios to
native and the GIL check (no timing asserts)."""

import json

import pytest

from o2o_core.benchmarks import fps as bench


def test_fps_benchmark_prints_times_ratios_and_gil_shares(capsys):
    assert bench.main(["--sizes", "600:60,3000:300", "--repeats", "1", "--cloud", "uniform"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    ran = bench.available_backends(bench.BACKENDS)
    for n, k in ((600, 60), (3000, 300)):
        for b in ran:
            assert result[f"fps_uniform_{n}_to_{k}_{b}_ms"] > 0
    assert result["gil_fps"] == "uniform 3000 -> 300"
    if "native" in ran:      # (the GIL release itself: tests/core/test_fps_native.py)
        assert result["fps_uniform_3000_to_300_torch_over_native"] > 0
        assert "gil_native_counter_share" in result and "gil_torch_counter_share" not in result
    assert result["threads"] == 1 and "cpu" in result


def test_fps_benchmark_rejects_unknown_backends():
    with pytest.raises(SystemExit):
        bench.main(["--backends", "torch,magic"])


def test_scan_cloud_has_the_requested_points():
    x = bench.make_cloud("scan", 5000)
    assert tuple(x.shape) == (1, 5000, 3)
