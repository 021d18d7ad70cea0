"""``o2o bench`` runs at the tiny preset and prints one JSON object as its last line (no timing asserts)."""

import json

from o2o_core.cli import main


def test_bench_tiny_prints_json_last_line(capsys):
    code = main(["bench", "--preset", "tiny", "--repeats", "1", "--yaw-samples", "2", "--bf16"])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    result = json.loads(out[-1])
    for key in ("latency_ms", "reference_ms", "floor_ms", "speedup", "max_abs_diff", "device", "n_scene",
                "n_object", "n_seeds", "feat_dim", "latency_bf16_ms", "bf16_max_abs_diff",
                "bf16_ap_change_points", "latency_yaw_ms", "yaw_cost_ratio", "reference_scaled", "yaw_extra_ms",
                "yaw_extra_for_4x_ms", "yaw_extra_ms_bf16", "native_vector_lanes"):
        assert key in result, key
    assert (result["n_scene"], result["n_object"], result["n_seeds"]) == (512, 64, 32)
    assert result["max_abs_diff"] <= 1e-4
    assert result["latency_ms"] > 0 and result["floor_ms"] > 0 and result["yaw_samples"] == 2
    assert "randomly initialised" in result["model"]


def test_bench_bad_arguments_exit_2(capsys):
    assert main(["bench", "--preset", "tiny", "--repeats", "0"]) == 2
    assert "--repeats" in capsys.readouterr().err
