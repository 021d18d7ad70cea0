"""Stacking's reference-protocol AP (experiments.reference_protocol) on hand-built reports."""

import gzip
import json

import numpy as np
import pytest

from experiments.reference_protocol import (
    main,
    protocol_trials,
    reference_protocol_ap,
    trials_per_scene_of,
)

SPLIT = "test_cat"

# three scenes of four trials (trial = 4 * scene + k): (offset m, label, ours' score, b-bbox's score)
SCENES = [
    [(0.010, 1, 0.9, 0.9), (0.030, 1, 0.7, 0.1), (0.300, 0, 0.2, 0.8), (0.060, 0, 0.4, 0.4)],
    [(0.015, 1, 0.3, 0.6), (0.500, 0, 0.5, 0.2), (0.040, 0, 0.6, 0.6), (0.070, 1, 0.9, 0.9)],
    [(0.005, 0, 0.8, 0.7), (0.025, 0, 0.2, 0.2), (0.080, 1, 0.3, 0.3), (0.200, 1, 0.1, 0.95)],
]
#: the protocol's pairs: each scene's only 0-2 cm trial and its only >= 10 cm trial
PAIRS = [(0, 2), (4, 5), (8, 11)]


def _band(offset):
    from o2o_core.evaluation.by_category import stack_offset_band
    return stack_offset_band(offset)


def make_report(scenes=SCENES, exact=False, scene_cats=None):
    trials = [t for t in range(4 * len(scenes))]
    rows = [row for scene in scenes for row in scene]
    cats = scene_cats or [f"cat{t // 4}" for t in trials]
    split = {"trials": len(trials), "positives": sum(r[1] for r in rows), "trials_in_split": len(trials),
             "categories": {"trial": trials, "scene": cats, "object": ["box"] * len(trials),
                            "stack_offset": [_band(r[0]) for r in rows]}}
    if exact:
        split["stacking"] = {"trial": trials, "scan": [t // 4 for t in trials], "offset_m": [r[0] for r in rows]}

    def run(method, col):
        return {"method": method, "run": method, "per_trial": {SPLIT: {
            "trial": trials[::-1], "label": [r[1] for r in rows][::-1], "score": [r[col] for r in rows][::-1]}}}

    return {"task": "stacking", "splits": {SPLIT: split}, "runs": [run("b-bbox", 3), run("ours", 2)]}


def test_pairs_are_the_stacked_and_a_far_ground_trial():
    for report, per_scene in ((make_report(), 4), (make_report(exact=True), None)):
        pairs, scenes, counts = protocol_trials(report, SPLIT, seed=3, trials_per_scene=per_scene)
        assert pairs.tolist() == [list(p) for p in PAIRS] and scenes.tolist() == [0, 1, 2]
        assert counts["used"] == 3 and counts["no_stacked"] == counts["no_ground"] == 0
    assert counts["proxy"] == "offset"


def test_ap_against_the_closed_form():
    """Ours on the pairs: scores 0.9 (+), 0.8 (-), 0.5 (-), 0.3 (+), 0.2 (-), 0.1 (+): AP =
    (1/1 + 2/4 + 3/6) / 3 = 2/3.  With the stacked trials counted positive (the reference's
    rule) the 0.8 becomes a positive: (1 + 1 + 3/4 + 4/6) / 4."""
    out = reference_protocol_ap(make_report(), SPLIT, seed=0, trials_per_scene=4, stacked_label="recorded",
                                draws=200)
    assert out["methods"]["ours"]["ap"] == pytest.approx(2 / 3, abs=1e-6)
    assert (out["trials"], out["positives"], out["stacked_positives"], out["ground_positives"]) == (6, 3, 2, 1)
    lo, hi = out["methods"]["ours"]["interval"]
    assert lo <= 2 / 3 <= hi
    # b-bbox: 0.95 (+), 0.9 (+), 0.8 (-), 0.7 (-), 0.6 (+), 0.2 (-): (1 + 1 + 3/5) / 3
    assert out["methods"]["b-bbox"]["ap"] == pytest.approx((2 + 3 / 5) / 3, abs=1e-6)
    margin = out["ours_vs_best_other"]
    assert margin["method"] == "b-bbox"
    assert margin["margin_points"] == pytest.approx(100 * (2 / 3 - 2.6 / 3), abs=1e-3)
    assert margin["interval_points"][0] <= margin["margin_points"] <= margin["interval_points"][1]
    ref = reference_protocol_ap(make_report(), SPLIT, trials_per_scene=4, draws=50)        # the default
    assert ref["methods"]["ours"]["ap"] == pytest.approx((1 + 1 + 3 / 4 + 4 / 6) / 4, abs=1e-6)
    assert ref["positives"] == 4 and ref["stacked_positives"] == 2


def test_scenes_without_either_trial_are_left_out():
    scenes = [list(s) for s in SCENES]
    scenes[1] = [(0.03, 1, 0.3, 0.6), (0.5, 0, 0.5, 0.2), (0.04, 0, 0.6, 0.6), (0.07, 1, 0.9, 0.9)]   # none near
    scenes[2] = [(0.005, 0, 0.8, 0.7), (0.025, 0, 0.2, 0.2), (0.08, 1, 0.3, 0.3), (0.09, 1, 0.1, 0.95)]  # none far
    for report, per_scene in ((make_report(scenes), 4), (make_report(scenes, exact=True), None)):
        pairs, _, counts = protocol_trials(report, SPLIT, trials_per_scene=per_scene)
        assert pairs.tolist() == [[0, 2]]
        assert (counts["scenes"], counts["used"], counts["no_stacked"], counts["no_ground"]) == (3, 1, 1, 1)


def test_exact_offsets_pick_the_nearest_trial_and_bands_draw_among_the_near_ones():
    scenes = [[(0.012, 1, 0.9, 0.9), (0.004, 0, 0.7, 0.1), (0.3, 0, 0.2, 0.8), (0.4, 0, 0.4, 0.4)]]
    pairs, _, _ = protocol_trials(make_report(scenes, exact=True), SPLIT)
    assert pairs[0, 0] == 1                                   # 4 mm, not 12 mm
    drawn = {tuple(protocol_trials(make_report(scenes), SPLIT, seed=s, trials_per_scene=4)[0][0])
             for s in range(20)}
    assert {p[0] for p in drawn} == {0, 1} and {p[1] for p in drawn} == {2, 3}   # bands: any of them


def test_scene_blocks_must_match_the_categories():
    cats = ["a", "a", "a", "b"] + ["c"] * 8               # scene 0's last trial is another scene's
    with pytest.raises(ValueError, match="differ in their categories"):
        protocol_trials(make_report(scene_cats=cats), SPLIT, trials_per_scene=4)
    with pytest.raises(ValueError, match="trials_per_scene"):
        protocol_trials(make_report(), SPLIT)


def test_manifest_gives_trials_per_scene_only_when_every_scan_is_full():
    manifest = {"config": {"trials_per_scene": 10}, "scans": 1380, "trials": 13800}
    assert trials_per_scene_of(manifest) == 10
    assert trials_per_scene_of({**manifest, "trials": 13799}) is None


def test_command_line(tmp_path, capsys):
    path = tmp_path / "stacking.json.gz"
    with gzip.open(path, "wt") as fh:
        json.dump(make_report(), fh)
    manifests = tmp_path / "manifests" / SPLIT
    manifests.mkdir(parents=True)
    (manifests / "manifest.json").write_text(json.dumps({"config": {"trials_per_scene": 4}, "scans": 3,
                                                         "trials": 12}))
    assert main([str(path), "--manifests", str(tmp_path / "manifests"), "--draws", "20",
                 "--stacked-label", "recorded"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["methods"]["ours"]["ap"] == pytest.approx(2 / 3, abs=1e-6)
    assert main([str(path)]) == 2                             # no scan per trial, no manifests
    assert np.isfinite(out[0]["ours_vs_best_other"]["margin_points"])
