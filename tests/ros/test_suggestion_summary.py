"""o2o eval-suggestions without the simulator: the summary's rates and intervals from hand-made
records, the figure of its success@1, and the geometric heuristic on a
synthetic table scan."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.suggestion_records import small_summary, trial

from o2o_afford_ros.tools.suggestion_summary import (
    method_stats,
    paired_difference,
    rate,
    split_summary,
)
from o2o_core.evaluation.suggestion_figure import success_figure
from o2o_core.evaluation.suggestion_heuristic import heuristic_scores, heuristic_suggestions


def test_rates_count_scenes_and_give_wilson_intervals():
    lists = [[trial(True), trial(False)], [trial(False), trial(True)], [trial(False, "phase1_drift")], [],
             [trial(None, "discarded"), trial(False)]]
    m = method_stats(lists, 2, "model")
    assert m["success_at_1"]["successes"] == 1 and m["success_at_1"]["scenes"] == 5
    assert m["success_at_k"]["successes"] == 2          # scene 2 succeeds at rank 2 only
    assert [r["scenes"] for r in m["ranks"]] == [4, 3]  # rank r over scenes that have an r-th pick
    assert [r["successes"] for r in m["ranks"]] == [1, 1]
    assert m["top1_failures"] == {"discarded": 1, "no_suggestion": 1, "phase1_drift": 1, "start_collision": 1}
    lo, hi = m["success_at_1"]["ci95"]
    assert lo < 0.2 < hi and hi < 0.7                   # Wilson 1/5: [0.036, 0.62]
    assert rate(0, 0)["rate"] is None


def test_split_summary_oracle_union_and_paired_differences():
    def rec(ours, rnd, heur):
        return {"methods": {"ours": {"suggestions": ours}}, "random": rnd, "heuristic": heur}

    records = [rec([trial(True)], [trial(False), trial(False), trial(True)], [trial(False)]),
               rec([trial(False)], [trial(False), trial(False), trial(False)], [trial(True)]),
               rec([trial(True)], [trial(False), trial(False), trial(False)], [trial(False)]),
               rec([trial(False)], [trial(False), trial(False), trial(False)], [trial(False)])]
    block = split_summary(records, ["ours"], 2, 3)
    assert block["oracle"]["successes"] == 1 and block["oracle"]["draws"] == 3   # any of all 3 draws
    assert block["methods"]["random"]["success_at_k"]["successes"] == 0          # best of the first 2
    assert block["any_simulated"]["successes"] == 3
    d = block["paired"]["ours-heuristic"]["success_at_1"]
    assert d["diff"] == pytest.approx(0.25) and d["ci95"][0] <= 0.25 <= d["ci95"][1]
    assert block["paired"]["ours-random"]["success_at_1"]["diff"] == pytest.approx(0.5)
    same = paired_difference(np.ones(30), np.ones(30))
    assert same == {"diff": 0.0, "ci95": [0.0, 0.0]}



def test_success_figure_draws_the_summary_and_refuses_another_schema(tmp_path):
    with pytest.raises(ValueError, match="schema"):
        success_figure({"schema": "other"}, tmp_path / "g.png")
    success_figure(small_summary(), tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000
    json.dumps(small_summary())                          # JSON-able as written


def _table_scan(step=0.01):
    """A 1 m x 1 m table top at z = 0.5 (1 cm grid, normals up) with a post at x 0.20-0.24,
    |y| <= 0.02 rising to z = 0.7."""
    g = np.arange(-0.5, 0.5 + 1e-9, step)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    top = np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.5)], axis=1)
    keep = ~((top[:, 0] >= 0.2) & (top[:, 0] <= 0.24) & (np.abs(top[:, 1]) <= 0.02))
    top = top[keep]
    px, py, pz = np.meshgrid(np.arange(0.2, 0.2401, step), np.arange(-0.02, 0.0201, step),
                             np.arange(0.51, 0.701, step), indexing="ij")
    post = np.stack([px.ravel(), py.ravel(), pz.ravel()], axis=1)
    xyz = np.concatenate([top, post])
    normals = np.zeros_like(xyz)
    normals[: len(top), 2] = 1.0
    normals[len(top):, 0] = -1.0                    # the post's side faces: not candidates
    return xyz, normals


def _object(sx=0.12, sy=0.04, sz=0.1):
    g = np.linspace(-0.5, 0.5, 6)
    pts = np.stack(np.meshgrid(g * sx, g * sy, g * sz, indexing="ij"), axis=-1).reshape(-1, 3)
    return pts


def test_the_heuristic_wants_full_support_and_a_free_swept_volume():
    xyz, normals = _table_scan()
    applicable = np.ones(len(xyz), bool)
    obj = _object()
    index = {tuple(np.round(p, 3)): i for i, p in enumerate(xyz)}
    near_post, centre, edge = index[(0.15, 0.0, 0.5)], index[(-0.2, -0.2, 0.5)], index[(0.5, -0.3, 0.5)]
    cand, score, best_yaw = heuristic_scores("placement", xyz, normals, applicable, obj, yaws=(0.0,))
    by = dict(zip(cand.tolist(), score.tolist()))
    assert by[centre] == 1.0                        # flat and free
    assert by[near_post] == 0.0                     # the long side reaches into the post
    assert 0.3 < by[edge] < 0.7                     # half the footprint hangs over the edge
    cand, score, best_yaw = heuristic_scores("placement", xyz, normals, applicable, obj, yaws=(0.0, np.pi / 2))
    by = dict(zip(cand.tolist(), zip(score.tolist(), best_yaw.tolist())))
    assert by[near_post][0] == 1.0 and by[near_post][1] == pytest.approx(np.pi / 2)   # turned, it fits
    picks = heuristic_suggestions("placement", xyz, normals, applicable, obj, top_k=3, min_distance=0.1)
    assert len(picks) == 3 and all(s == 1.0 for _, _, s in picks)
    pts = xyz[[i for i, _, _ in picks]]
    assert min(np.linalg.norm(pts[a] - pts[b]) for a in range(3) for b in range(a)) >= 0.1
    with pytest.raises(ValueError, match="placement and fitting"):
        heuristic_suggestions("pushing", xyz, normals, applicable, obj)
