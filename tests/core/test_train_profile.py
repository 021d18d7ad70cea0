"""``python -m o2o_core.benchmarks.grouped_training --profile``: the profile of a grouped step."""

import json

import pytest

from o2o_core.benchmarks.grouped_training import PROFILED_FUNCTIONS, main, profile_train_step

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_profile_reports_phases_point_ops_and_top_ops(tiny_preset):
    out = profile_train_step(tiny_preset, "ours", groups=2, queries=2, threads=None, steps=1, top=5)
    assert out["step_ms"] == pytest.approx(out["forward_ms"] + out["backward_ms"] + out["optimiser_ms"])
    assert min(out["forward_ms"], out["backward_ms"], out["optimiser_ms"]) > 0
    assert set(out["functions_ms"]) == {f"{m.rsplit('.', 1)[1]}.{n}" for m, n in PROFILED_FUNCTIONS}
    funcs = out["functions_ms"]
    assert funcs["neighbors.knn"] > 0 and funcs["fps.farthest_point_sample"] > 0   # the ops were found
    assert funcs["neighbors.knn"] >= funcs["neighbors._knn_brute"]                 # cumulative: callees inside
    ops = out["top_ops"]
    assert len(ops) == 5 and [o["self_cpu_ms"] for o in ops] == sorted((o["self_cpu_ms"] for o in ops), reverse=True)
    assert any(o["op"] == "aten::mm" for o in ops)


def test_profile_command_prints_one_json_line(capsys, monkeypatch):
    import o2o_core.benchmarks.grouped_training as gt

    seen = {}

    def fake(*args, **kwargs):
        seen.update(args=args, kwargs=kwargs)
        return {"step_ms": 1.0}

    monkeypatch.setattr(gt, "profile_train_step", fake)
    main(["--profile", "--method", "b-posnor", "--steps", "2", "--per-tensor-adam"])
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert json.loads(line)["step_ms"] == 1.0
    assert seen["args"][1] == "b-posnor" and seen["args"][5] == 2 and seen["kwargs"] == {"foreach_adam": False}
    with pytest.raises(SystemExit):
        main([])                                     # --profile is the only thing the module runs
