"""experiments.planner_report: docs/RESULTS.md's 'What a planner gets' section of an
``o2o eval-suggestions`` summary (built here from hand-made per-scene records)."""

from __future__ import annotations

import pytest
from helpers.suggestion_records import small_summary

from experiments.planner_report import planner_section


def test_planner_section_renders_every_method_with_counts():
    text = planner_section(small_summary(), "docs/results/eval_suggestions.json")
    assert text.startswith("## What a planner gets")
    assert "**placement, test_cat** (6 scenes; oracle 0 % [0-39] (0/6))" in text
    assert "| `ours` | 50 % [19-81] (3/6) | 100 % [61-100] (6/6) | 50, 100 | start_collision 3 |" in text
    assert "| random point | 0 % [0-39] (0/6) |" in text
    assert "| geometric heuristic | 33 % [10-70] (2/6) |" in text
    assert text.index("| `ours`") < text.index("| random point") < text.index("| geometric heuristic")
    assert "ours-heuristic +17 pts" in text and "`docs/results/eval_suggestions.json`" in text
    with pytest.raises(ValueError, match="schema"):
        planner_section({"schema": "other"})
