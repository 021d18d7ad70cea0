"""Stacking's query-distance bands: recorded by ``o2o eval``, tabled like a category role."""

import json

import numpy as np
import pytest
from helpers.tiny_runs import tiny, write_splits

from o2o_core import cli
from o2o_core.data import TrialDataset
from o2o_core.evaluation.by_category import (
    category_metrics,
    recorded_roles,
    stack_offset_band,
    stack_offset_bands,
)
from o2o_core.evaluation.report import category_table

TINY = tiny()


@pytest.mark.parametrize("offset, band", [(0.0, "0-2 cm"), (0.0199, "0-2 cm"), (0.02, "2-5 cm"),
                                          (0.0499, "2-5 cm"), (0.05, "5-10 cm"), (0.0999, "5-10 cm"),
                                          (0.1, ">= 10 cm"), (3.0, ">= 10 cm")])
def test_bands_at_their_edges(offset, band):
    assert stack_offset_band(offset) == band


def test_band_names_sort_in_distance_order():
    names = [stack_offset_band(x) for x in (0.0, 0.03, 0.07, 0.5)]
    assert sorted(names) == names


def test_stacking_data_without_offsets_gives_no_bands():
    class Metas:
        def __init__(self, metas):
            self.metas = metas

        def trial_meta(self, i):
            return self.metas[i]

    assert stack_offset_bands(Metas([{"stack_offset": 0.01}, {"stack_offset": 0.2}]), [0, 1]) == \
        ["0-2 cm", ">= 10 cm"]
    assert stack_offset_bands(Metas([{"stack_offset": 0.01}, {"synthetic": True}]), [0, 1]) is None


@pytest.fixture(scope="module")
def stacking_report(tmp_path_factory):
    root = tmp_path_factory.mktemp("stack")
    data = root / "data"
    write_splits(data, "stacking", scans=4, trials_per_scan=10, n=256, m=48)
    run = root / "run"
    assert cli.main(["train", "--task", "stacking", "--data", str(data), "--out", str(run), "--steps", "2",
                     *TINY]) == 0
    out = root / "report.json"
    assert cli.main(["eval", "--task", "stacking", "--data", str(data), "--runs", str(run), "--out", str(out),
                     "--no-progress", "--threads", "2"]) == 0
    return data, json.loads(out.read_text())


def test_eval_records_each_trials_band_from_its_meta(stacking_report):
    data, report = stacking_report
    for split, info in report["splits"].items():
        ds = TrialDataset(data / "stacking" / split)
        block = info["categories"]
        want = [stack_offset_band(ds.trial_meta(i)["stack_offset"]) for i in block["trial"]]
        assert block["stack_offset"] == want and len(set(want)) >= 2
        assert recorded_roles(block) == ("scene", "object", "stack_offset")


def test_band_ap_is_the_ap_of_exactly_those_trials(stacking_report):
    from o2o_core.evaluation.metrics import average_precision

    _, report = stacking_report
    run = report["runs"][0]
    split = "test_cat"
    rows = category_metrics(report, {"ours": run}, split, "stack_offset")
    band_of = dict(zip(report["splits"][split]["categories"]["trial"],
                       report["splits"][split]["categories"]["stack_offset"]))
    per = run["per_trial"][split]
    for band, row in rows.items():
        keep = [k for k, t in enumerate(per["trial"]) if band_of[t] == band]
        labels = np.asarray(per["label"])[keep]
        assert row["trials"] == len(keep) and row["positives"] == int(labels.sum())
        if labels.sum():
            assert row["ap"]["ours"] == pytest.approx(average_precision(np.asarray(per["score"])[keep], labels))


def test_tables_show_the_bands_after_the_categories(stacking_report, capsys):
    _, report = stacking_report
    split = "test_cat"
    by_role = {role: category_metrics(report, {"ours": report["runs"][0]}, split, role)
               for role in recorded_roles(report["splits"][split]["categories"])}
    lines = category_table({"methods": {"ours": None}, "by_category": by_role}).splitlines()
    roles = [line.split("|")[1].strip() for line in lines[2:]]
    assert roles.index("stack_offset") > max(i for i, r in enumerate(roles) if r == "object")
    bands = [line.split("|")[2].strip() for line in lines[2:] if line.startswith("| stack_offset |")]
    assert len(bands) >= 2 and bands == sorted(bands, key=lambda b: [stack_offset_band(x) for x in
                                                                  (0.0, 0.03, 0.07, 0.5)].index(b))


def test_eval_records_each_trials_scan_and_exact_offset(stacking_report):
    """What stacking's reference protocol reads (experiments.reference_protocol)."""
    from experiments.reference_protocol import protocol_trials, reference_protocol_ap

    data, report = stacking_report
    for split, info in report["splits"].items():
        ds = TrialDataset(data / "stacking" / split)
        block = info["stacking"]
        assert block["trial"] == info["categories"]["trial"]
        assert block["offset_m"] == [ds.trial_meta(i)["stack_offset"] for i in block["trial"]]
        pairs = list(zip(ds.shard_index[block["trial"]].tolist(), ds.scan_index[block["trial"]].tolist()))
        same = [[a == b for b in pairs] for a in pairs]
        assert [[x == y for y in block["scan"]] for x in block["scan"]] == same      # one number per scan
        assert len(set(block["scan"])) == len(set(pairs)) >= 2
        _, _, counts = protocol_trials(report, split)
        assert counts["proxy"] == "offset" and counts["scenes"] == len(set(pairs))
        out = reference_protocol_ap(report, split, draws=20)
        assert out["trials"] == 2 * out["used"]
