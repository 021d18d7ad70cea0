"""experiments.planner_report: docs/RESULTS.md's 'What a planner gets' section of an
``o2o eval-suggestions`` summary (built here from hand-made per-scene records)."""

from __future__ import annotations

import pytest

from experiments.planner_report import planner_section
from o2o_afford_ros.tools.suggestion_summary import split_summary


def _t(label, reason=None):
    return {"point_index": 0, "yaw": 0.0, "score": None, "label": label,
            "reason": reason or ("stable" if label else "start_collision"), "pose_gap_m": None}


def _summary():
    records = [{"methods": {"ours": {"suggestions": [_t(i % 2 == 0), _t(True)]}},
                "random": [_t(False)] * 20, "heuristic": [_t(i % 3 == 0)]} for i in range(6)]
    block = split_summary(records, ["ours"], 2, 20)
    return {"schema": "o2o-eval-suggestions/1",
            "config": {"top_k": 2, "oracle_draws": 20, "node_parameters": {"yaw_samples": 1}},
            "results": {"placement": {"test_cat": block}}, "run": {"date": "2026-12-30", "workers": 2, "cpu": "X"}}


def test_planner_section_renders_every_method_with_counts():
    text = planner_section(_summary(), "docs/results/eval_suggestions.json")
    assert text.startswith("## What a planner gets")
    assert "**placement, test_cat** (6 scenes; oracle 0 % [0-39] (0/6))" in text
    assert "| `ours` | 50 % [19-81] (3/6) | 100 % [61-100] (6/6) | 50, 100 | start_collision 3 |" in text
    assert "| random point | 0 % [0-39] (0/6) |" in text
    assert "| geometric heuristic | 33 % [10-70] (2/6) |" in text
    assert text.index("| `ours`") < text.index("| random point") < text.index("| geometric heuristic")
    assert "ours-heuristic +17 pts" in text and "`docs/results/eval_suggestions.json`" in text
    with pytest.raises(ValueError, match="schema"):
        planner_section({"schema": "other"})
