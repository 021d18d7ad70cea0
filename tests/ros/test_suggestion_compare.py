"""The paired per-scene comparison of two eval-suggestions runs, on hand-made records whose
answer is known."""

from __future__ import annotations

import json

import pytest

from o2o_afford_ros.tools.suggestion_compare import compare, main, mcnemar_exact
from o2o_afford_ros.tools.suggestion_eval import PLAN_NAME, RECORDS_NAME


def _record(index, top1, later=False, seed=None, task="placement", split="train_cat_test_shape"):
    """A scene whose top pick succeeds iff ``top1`` (None: no suggestion); ``later``: rank 2 does."""
    sugg = [] if top1 is None else [{"label": bool(top1), "reason": "x"}, {"label": bool(later), "reason": "x"}]
    return {"task": task, "split": split, "index": index, "scene_seed": 1000 + index if seed is None else seed,
            "held": {"category": "mug", "index": 0, "yaw": 0.0, "scale": 1.0},
            "methods": {"ours": {"suggestions": sugg}}}


def _records(rows):
    return {(r["task"], r["split"], r["index"]): r for r in rows}


def test_a_variant_that_wins_on_most_scenes_has_an_interval_above_zero():
    # 40 scenes: both succeed on 10, both fail on 10, the variant alone on 18, the base alone on 2
    base = _records([_record(j, j < 10 or 38 <= j) for j in range(40)])
    var = _records([_record(j, j < 10 or 20 <= j < 38) for j in range(40)])
    b = compare(base, var, k=2)["placement"]["train_cat_test_shape"]
    one = b["success_at_1"]
    assert b["scenes"] == 40 and (one["wins"], one["losses"]) == (18, 2)
    assert one["diff"] == pytest.approx(16 / 40)
    assert one["ci95"][0] > 0
    assert one["mcnemar_p"] == pytest.approx(mcnemar_exact(18, 2)) and one["mcnemar_p"] < 0.001
    assert b["base"]["success_at_1"]["successes"] == 12 and b["variant"]["success_at_1"]["successes"] == 28
    # swapped roles: the same size, the other sign
    back = compare(var, base, k=2)["placement"]["train_cat_test_shape"]["success_at_1"]
    assert back["diff"] == pytest.approx(-16 / 40) and back["ci95"][1] < 0


def test_a_tie_per_scene_has_an_interval_around_zero_and_success_at_k_counts_rank_two():
    # the variant's top pick fails where the base's succeeds and vice versa, equally often
    base = _records([_record(j, j % 2 == 0) for j in range(30)])
    var = _records([_record(j, j % 2 == 1, later=True) for j in range(30)])
    b = compare(base, var, k=2)["placement"]["train_cat_test_shape"]
    assert b["success_at_1"]["diff"] == 0 and b["success_at_1"]["ci95"][0] < 0 < b["success_at_1"]["ci95"][1]
    assert b["success_at_1"]["mcnemar_p"] == pytest.approx(1.0)
    assert b["variant"]["success_at_k"]["successes"] == 30            # rank 2 always succeeds
    assert b["success_at_k"]["wins"] == 15 and b["success_at_k"]["losses"] == 0
    # k = 1: success@k is success@1
    assert compare(base, var, k=1)["placement"]["train_cat_test_shape"]["success_at_k"]["diff"] == 0


def test_only_shared_scenes_count_and_other_scenes_are_refused():
    base = _records([_record(j, True) for j in range(10)])
    var = _records([_record(j, False) for j in range(6)] + [_record(3, None, task="fitting")])
    res = compare(base, var, k=2)
    assert res["placement"]["train_cat_test_shape"]["scenes"] == 6 and "fitting" not in res
    assert res["placement"]["train_cat_test_shape"]["variant"]["success_at_1"]["successes"] == 0
    other = _records([_record(j, True, seed=5) for j in range(6)])
    with pytest.raises(ValueError, match="not the same scenes"):
        compare(base, other)


def test_mcnemar_exact_values():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 0) == pytest.approx(2 / 32)       # 2 * (1/2)^5
    assert mcnemar_exact(3, 3) == 1.0
    assert mcnemar_exact(1, 9) == pytest.approx(2 * 11 / 1024)


def test_command_line_reads_records_folders(tmp_path, capsys):
    for name, ok in (("base", lambda j: j < 5), ("var", lambda j: j < 15)):
        d = tmp_path / name
        d.mkdir()
        (d / PLAN_NAME).write_text(json.dumps({"seed": 1, "top_k": 2, "node_params": {"yaw_samples": 4}}))
        (d / RECORDS_NAME).write_text("".join(json.dumps(_record(j, ok(j))) + "\n" for j in range(20)))
    out = tmp_path / "cmp.json"
    assert main([str(tmp_path / "base"), str(tmp_path / "var"), "--json", str(out)]) == 0
    assert "| var | placement, train_cat_test_shape | 20 |" in capsys.readouterr().out
    got = json.loads(out.read_text())["variants"]["var"]
    assert got["node_params"] == {"yaw_samples": 4}
    assert got["results"]["placement"]["train_cat_test_shape"]["success_at_1"]["diff"] == pytest.approx(0.5)
