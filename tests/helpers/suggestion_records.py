"""Hand-made per-scene records of ``o2o eval-suggestions`` and a summary built from them,
shared by the summary/figure tests and the planner-section tests."""

from __future__ import annotations

from o2o_afford_ros.tools.suggestion_summary import split_summary


def trial(label, reason=None) -> dict:
    """One simulated suggestion: success ``label`` (None: discarded) and its reason."""
    return {"point_index": 0, "yaw": 0.0, "score": None, "label": label,
            "reason": reason or ("stable" if label else "start_collision"), "pose_gap_m": None}


def small_summary() -> dict:
    """A summary JSON of 6 placement test_cat scenes: ours (top-2), random (20 draws), heuristic."""
    records = [{"methods": {"ours": {"suggestions": [trial(i % 2 == 0), trial(True)]}},
                "random": [trial(False)] * 20, "heuristic": [trial(i % 3 == 0)]} for i in range(6)]
    block = split_summary(records, ["ours"], 2, 20)
    return {"schema": "o2o-eval-suggestions/1",
            "config": {"top_k": 2, "oracle_draws": 20, "node_parameters": {"yaw_samples": 1}},
            "results": {"placement": {"test_cat": block}}, "run": {"date": "2026-12-30", "workers": 2, "cpu": "X"}}
