"""``o2o bench`` runs at the tiny preset and prints one JSON object as its last line (no timing asserts)."""

import json

import pytest

from o2o_core.cli import main
from o2o_core.platform.cpu_features import CpuFeatures, cpu_features

NATIVE_BF16 = CpuFeatures(model="Simulated Xeon (AMX)", machine="x86_64",
                          flags=frozenset({"avx2", "avx512f", "amx_bf16", "amx_tile"}))
NO_BF16 = CpuFeatures(model="Simulated EPYC Zen 1", machine="x86_64", flags=frozenset({"avx2", "fma"}))


def test_bench_tiny_prints_json_last_line(capsys):
    code = main(["bench", "--preset", "tiny", "--repeats", "1", "--yaw-samples", "2", "--bf16",
                 "--dense-points", "2000"])
    captured = capsys.readouterr()
    out = captured.out.strip().splitlines()
    assert code == 0
    result = json.loads(out[-1])
    for key in ("latency_ms", "reference_ms", "floor_ms", "speedup", "max_abs_diff", "device", "n_scene",
                "n_object", "n_seeds", "feat_dim", "latency_yaw_ms", "yaw_cost_ratio", "reference_scaled",
                "yaw_extra_ms", "yaw_extra_for_4x_ms", "native_vector_lanes", "cpu_features"):
        assert key in result, key
    assert result["cpu_features"] == cpu_features().as_dict()
    assert cpu_features().model in result["device"]
    if cpu_features().native_bf16:  # this machine computes bf16: the bf16 path is timed
        assert result["bf16_dtype_used"] == "bf16" and "latency_bf16_ms" in result
    else:  # it would be emulated: fp32 is used, with one warning
        assert result["bf16_dtype_used"] == "fp32" and "latency_bf16_ms" not in result
        assert "no native bf16" in result["bf16_fallback"]
        assert captured.err.count("no native bf16") == 1
    assert (result["n_scene"], result["n_object"], result["n_seeds"]) == (512, 64, 32)
    assert result["max_abs_diff"] <= 1e-4
    assert result["latency_ms"] > 0 and result["floor_ms"] > 0 and result["yaw_samples"] == 2
    assert "randomly initialised" in result["model"]
    assert result["dense_points"] == 2000 and result["latency_dense_ms"] > 0   # 2000 -> 512 points first
    assert result["dense_timings_ms"]["downsample_ms"] > 0


@pytest.mark.parametrize("features", [NATIVE_BF16, NO_BF16], ids=["native-bf16", "no-bf16"])
def test_bench_bf16_follows_the_cpu_features(features):
    from o2o_core.benchmarks.inference import run_benchmark

    result = run_benchmark(preset="tiny", repeats=1, yaw_samples=2, bf16=True, features=features)
    assert result["cpu_features"] == features.as_dict()
    assert result["cpu_features"]["native_bf16"] is features.native_bf16
    if features.native_bf16:
        for key in ("latency_bf16_ms", "bf16_max_abs_diff", "bf16_ap_change_points", "yaw_extra_ms_bf16"):
            assert key in result, key
        assert result["bf16_dtype_used"] == "bf16" and "bf16_fallback" not in result
    else:
        assert result["bf16_dtype_used"] == "fp32" and "Simulated EPYC" in result["bf16_fallback"]
        assert not any(key.startswith("latency_bf16") or key.endswith("_bf16") for key in result)


def test_bench_bad_arguments_exit_2(capsys):
    assert main(["bench", "--preset", "tiny", "--repeats", "0"]) == 2
    assert "--repeats" in capsys.readouterr().err
    assert main(["bench", "--preset", "tiny", "--dense-points", "-1"]) == 2
    assert "--dense-points" in capsys.readouterr().err
