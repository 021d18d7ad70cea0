"""experiments.results_tables renders RESULTS.md's tables from the run's records."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers.results_fixtures import make_run
from test_reference_protocol import make_report as stacking_report

from experiments.records_io import Records, copy_records
from experiments.reference_protocol import reference_protocol_ap
from experiments.results_tables import (
    ablation_margin_table,
    ablation_rate_table,
    base_rate_table,
    category_rate_table,
    category_table,
    category_tables,
    comparison_rate_table,
    curve_steps,
    curves_table,
    evaluation_reports,
    main,
    rate_ablation_margin_table,
    rate_verdict_table,
    reference_protocol_table,
    splits_table,
    training_table,
    verdict_table,
)
from experiments.summary import build_summary
from o2o_core.evaluation.bootstrap import bootstrap_ap_difference
from o2o_core.evaluation.metrics import binary_metrics, rate_matched_average_precision, roc_auc


@pytest.fixture
def records(tmp_path):
    truth = make_run(tmp_path / "run")
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs",
                 tmp_path / "records")
    return Records.at(tmp_path / "records"), truth


def test_splits_table_reads_manifests(tmp_path):
    split = tmp_path / "data" / "fitting" / "train_cat_train_shape"
    split.mkdir(parents=True)
    split.joinpath("manifest.json").write_text(json.dumps(
        {"trials": 200, "positives": 30, "scenes": 10, "runs": [{"wall_s": 40.0}, {"wall_s": 2.4}]}))
    table = splits_table(Records(tmp_path / "data", None, tmp_path / "runs", tmp_path / "runs" / "eval"))
    assert "| fitting | train_cat_train_shape | training | 200 | 30 | 15.0 % | 10 | 42 |" in table


def test_training_table_takes_each_task_at_ours_last_validated_step(records):
    records, truth = records
    table = training_table(records)
    for task, stop in truth["stops"].items():
        for method in ("ours", "b-bbox"):
            rows = truth["logs"][(task, method)]
            wall = [r["wall_s"] for r in rows if r["step"] == stop][-1]
            threads = truth["threads"][(task, method)]
            rate = np.median([r["samples_per_s"] for r in rows])
            assert (f"| {task} | {method} | {stop} | {wall:.0f} | {wall * threads / 3600:.2f} | {threads} | "
                    f"{rows[-1]['step']} | {rate:.1f} |") in table
    assert "| placement | ours | 600 |" in table and "| placement | ours | 650 |" not in table


def test_learning_curve_columns_end_at_each_tasks_table_step(records):
    records, truth = records
    assert curve_steps(records, "placement", points=4) == [200, 400, 600]
    assert curve_steps(records, "fitting", points=4) == [300, 600, 900]
    assert curve_steps(records, "fitting", every=400) == [400, 800, 900]
    table = curves_table(records, points=4)
    ap = {r["step"]: r["val_ap"] for r in truth["logs"][("fitting", "b-posnor")] if "val_ap" in r}
    assert "| b-posnor | " + " | ".join(f"{100 * ap[s]:.1f}" for s in (300, 600, 900)) + " |" in table
    assert "fitting (table step 900):" in table and "placement (table step 600):" in table


def test_verdict_compares_ours_with_the_best_other_method_at_the_table_step(records):
    records, truth = records
    summary = build_summary(records, draws=100)
    table = verdict_table(summary)
    for split in ("train_cat_test_shape", "test_cat"):
        m = summary["tasks"]["placement"]["evaluation"][split]["ours_vs_best_other"]
        lo, hi = m["interval_points"]
        assert (f"| placement | {split} | 600 | {100 * m['ours_ap']:.1f} | ablated | {100 * m['other_ap']:.1f} | "
                f"{m['margin_points']:+.1f} | {lo:+.1f} .. {hi:+.1f} | {'yes' if m['margin_points'] > 0 else 'no'} |"
                ) in table
    assert "b-3branch" not in table.split("placement")[1].split("fitting")[0]
    ablation = ablation_margin_table(summary)
    assert len([line for line in ablation.splitlines() if line.startswith("| fitting | ")]) == 2


def test_category_tables_show_every_methods_ap_per_category_the_rows_best_bold(records):
    summary = build_summary(records[0], 50, 0)
    text = category_tables(summary)
    # placement's report records its trials' categories, fitting's does not
    assert text.count("**placement, `") == 2 and "**fitting" not in text
    result = summary["tasks"]["placement"]["evaluation"]["test_cat"]
    table = category_table(result)
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[3:-1]]
            for line in table.splitlines()[2:]}
    assert set(rows) == {("scene", "cabinet"), ("scene", "safe"), ("scene", "table"),
                         ("object", "bowl"), ("object", "mug")}
    methods = list(result["methods"])
    for (role, category), cells in rows.items():
        entry = result["by_category"][role][category]
        assert cells[0] == str(entry["trials"]) and cells[1].startswith(f"{entry['positives']} (")
        aps = [entry["ap"][m] for m in methods]
        if role == "scene" and category == "safe":            # no positive: no AP, nothing bold
            assert cells[2:] == ["n/a"] * len(methods)
            continue
        best = max(aps)
        for cell, ap in zip(cells[2:], aps):
            assert cell == (f"**{100 * ap:.1f}**" if ap == best else f"{100 * ap:.1f}")
    assert category_table(summary["tasks"]["fitting"]["evaluation"]["test_cat"]) is None
    # one method alone: its APs, nothing bold (bold marks the best of a comparison)
    alone = {**result, "methods": {"ours": result["methods"]["ours"]}}
    assert "**" not in category_table(alone) and f"{100 * result['by_category']['scene']['table']['ap']['ours']:.1f}" \
        in category_table(alone)


def test_a_report_without_per_trial_scores_gives_no_interval(tmp_path):
    def run(method, ap_shape, ap_cat):
        return {"method": method, "step": 40, "metrics": {"train_cat_test_shape": {"ap": ap_shape, "f_score": 0.5},
                                                          "test_cat": {"ap": ap_cat, "f_score": 0.5}}}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "fitting.json").write_text(json.dumps(
        {"task": "fitting", "runs": [run("ours", 0.8, 0.5), run("b-bbox", 0.7, 0.6), run("ablated", 0.75, 0.55)]}))
    summary = build_summary(Records.at(tmp_path))
    table = verdict_table(summary)
    assert "| fitting | train_cat_test_shape | 40 | 80.0 | ablated | 75.0 | +5.0 |  | yes |" in table
    assert "| fitting | test_cat | 40 | 50.0 | b-bbox | 60.0 | -10.0 |  | no |" in table
    assert "| fitting | test_cat | 40 | 50.0 | 55.0 | -5.0 |  |" in ablation_margin_table(summary)


def test_records_and_the_runs_own_directories_give_the_same_tables(records, tmp_path, capsys):
    main(["--records", str(tmp_path / "records"), "--draws", "30"])
    from_records = capsys.readouterr().out
    run = tmp_path / "run"
    main(["--data", str(run / "data"), "--eval-data", str(run / "data-eval"), "--runs", str(run / "runs"),
          "--draws", "30"])
    assert capsys.readouterr().out == from_records
    for heading in ("Comparison (paper Table 1 format)", "Ablation (paper's ablation table format)",
                    "Does ours have the best AP?", "Ours against the ablation", "Data", "Training",
                    "Learning curves"):
        assert f"### {heading}" in from_records
    assert "- placement: b-3branch (step 300) is not at the table step 600; left out" in from_records


def test_bootstrap_interval_brackets_the_observed_difference():
    rng = np.random.default_rng(0)
    labels = (rng.random(400) < 0.3).astype(int)
    good = labels + rng.normal(0, 0.5, 400)          # informative scores
    bad = rng.normal(0, 1, 400)                      # uninformative
    lo, hi = bootstrap_ap_difference(good, bad, labels, draws=300)
    assert 0 < lo < hi                                # good beats bad, clearly
    lo, hi = bootstrap_ap_difference(good, good, labels, draws=50)
    assert lo == hi == 0
    assert not math.isnan(lo)


def _table_blocks(markdown: str) -> list[str]:
    """Each run of consecutive Markdown table lines, as one string."""
    blocks, current = [], []
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            blocks.append("\n".join(current))
            current = []
    return blocks


def test_every_table_of_the_run_renders_from_the_committed_records(capsys):
    """`python -m experiments.results_tables --records experiments/records` prints
    the page's comparison and ablation tables (paper formats) and every other table it
    prints is on docs/RESULTS.md as it stands: the tables come from the records alone."""
    repo = Path(__file__).resolve().parents[2]
    assert main(["--records", str(repo / "experiments/records")]) == 0
    printed = capsys.readouterr().out
    page = (repo / "docs/RESULTS.md").read_text()
    printed_blocks = _table_blocks(printed)
    for heading in ("## Comparison (paper Table 1 format)", "## Ablation (paper's ablation table format)"):
        section = page.split(heading, 1)[1].split("\n## ", 1)[0].split("\n### ", 1)[0]
        assert _table_blocks(section)[0] in printed_blocks, heading
    page_blocks = _table_blocks(page)
    missing = [b.splitlines()[0] for b in printed_blocks if b not in page_blocks]
    assert not missing, f"tables printed but not on docs/RESULTS.md: {missing}"


def _rows(table: str) -> dict[tuple, list[str]]:
    """{(first cells...): the other cells} of a Markdown table, keyed by its first ``key`` cells."""
    out = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.split("|")[1:-1]]
        out[tuple(cells[:3])] = cells[3:]
    return out


def _task_rows(table: str) -> dict[tuple[str, str], list[str]]:
    """{(task, method name): cells} of a paper-format table (the task is named on its first row)."""
    rows, task = {}, None
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.split("|")[1:-1]]
        task = cells[0] or task
        rows[(task, cells[1])] = [c.replace("**", "") for c in cells[2:]]
    return rows


def test_rate_independent_comparison_and_ablation_tables_show_every_cell(records):
    records, truth = records
    table = comparison_rate_table(evaluation_reports(records))
    assert table.splitlines()[0] == "| task | method | AP at π_ref (%) | ROC-AUC (%) |"
    rows = _task_rows(table)
    assert set(rows) == {(t, m) for t in ("placement", "fitting") for m in ("B-PosNor", "B-Bbox", "B-3Branch", "Ours")}
    for task in ("placement", "fitting"):
        training = truth["manifests"][("data", task, "train_cat_train_shape")]
        rate = training["positives"] / training["trials"]
        assert f"{task} {100 * rate:.1f} % (training split train_cat_train_shape, its manifest" in table
        ours = next(r for r in truth["reports"][task]["runs"] if r["method"] == "ours")["per_trial"]
        splits = ("train_cat_test_shape", "test_cat")
        matched = [rate_matched_average_precision(ours[s]["score"], ours[s]["label"], rate) for s in splits]
        auc = [roc_auc(ours[s]["score"], ours[s]["label"]) for s in splits]
        assert rows[(task, "Ours")] == [" / ".join(f"{100 * v:.1f}" for v in matched),
                                        " / ".join(f"{100 * v:.1f}" for v in auc)]
    ablation = _task_rows(ablation_rate_table(evaluation_reports(records)))
    assert set(ablation) == {(t, m) for t in ("placement", "fitting") for m in ("Ablated", "Ours")}
    assert all("n/a" not in cell for cells in ablation.values() for cell in cells)


def test_rate_margin_and_base_rate_tables_show_every_cell(records):
    records, _ = records
    summary = build_summary(records, draws=50)
    verdict = _rows(rate_verdict_table(summary))
    margins = _rows(rate_ablation_margin_table(summary))
    base = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[3:-1]]
            for line in base_rate_table(summary).splitlines()[2:]}
    for task in ("placement", "fitting"):
        entry = summary["tasks"][task]
        for split, result in entry["evaluation"].items():
            for metric, label in (("rate_matched_ap", "AP at π_ref"), ("auc", "ROC-AUC")):
                m = result[f"ours_vs_best_other_{metric}"]
                lo, hi = m["interval_points"]
                assert verdict[(task, split, label)] == [
                    f"{100 * m[f'ours_{metric}']:.1f}", m["method"], f"{100 * m[f'other_{metric}']:.1f}",
                    f"{m['margin_points']:+.1f}", f"{lo:+.1f} .. {hi:+.1f}", "yes" if m["margin_points"] > 0 else "no"]
                a = result[f"ours_vs_ablated_{metric}"]
                assert margins[(task, split, label)][:3] == [
                    f"{100 * a[f'ours_{metric}']:.1f}", f"{100 * a[f'other_{metric}']:.1f}", f"{a['margin_points']:+.1f}"]
            ours = result["methods"]["ours"]
            assert base[(task, split)] == [f"{100 * result['positives'] / result['trials']:.1f}",
                                           f"{100 * entry['reference_rate']['value']:.1f}", f"{100 * ours['ap']:.1f}",
                                           f"{100 * ours['rate_matched_ap']:.1f}", f"{100 * ours['auc']:.1f}"]


def test_category_rate_tables_show_every_methods_rate_matched_ap_and_auc(records):
    summary = build_summary(records[0], 50, 0)
    result = summary["tasks"]["placement"]["evaluation"]["test_cat"]
    methods = list(result["methods"])
    table = category_rate_table(result)
    assert table.splitlines()[0] == ("| role | category | trials | positives | "
                                     + " | ".join(f"{m} AP at π_ref / ROC-AUC (%)" for m in methods) + " |")
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[5:-1]]
            for line in table.splitlines()[2:]}
    assert set(rows) == {("scene", "cabinet"), ("scene", "safe"), ("scene", "table"),
                         ("object", "bowl"), ("object", "mug")}
    for (role, category), cells in rows.items():
        entry = result["by_category"][role][category]
        assert len(cells) == len(methods)
        for key, part in (("rate_matched_ap", 0), ("auc", 1)):
            values = [entry[key][m] for m in methods]
            best = max((v for v in values if v is not None), default=None)
            for cell, value in zip(cells, values):
                text = "n/a" if value is None else f"{100 * value:.1f}"
                assert cell.split(" / ")[part] == (f"**{text}**" if value is not None and value == best else text)
    assert rows[("scene", "safe")] == ["n/a / n/a"] * len(methods)       # no positive: neither is defined
    text = category_tables(summary)
    assert text.count("AP at π_ref / ROC-AUC (%)") > 0 and text.count("The same trials, AP at π_ref") == 2


def test_stackings_reference_protocol_ap_stands_beside_its_ap_in_the_summary_and_its_table(records, tmp_path):
    """A stacking report of three scenes of four trials (trial = 4 x scene + k, no scan
    recorded, so the split manifest's trials per scene tells the scenes apart)."""
    records, _ = records
    report = stacking_report()
    for run in report["runs"]:
        per = run["per_trial"]["test_cat"]
        run.update(step=None, metrics={"test_cat": binary_metrics(per["score"], per["label"])})
    (tmp_path / "records" / "eval" / "stacking.json").write_text(json.dumps(report))
    split = tmp_path / "records" / "data-eval" / "stacking" / "test_cat"
    split.mkdir(parents=True)
    split.joinpath("manifest.json").write_text(json.dumps(
        {"trials": 12, "positives": 6, "scans": 3, "scenes": 3, "config": {"trials_per_scene": 4}}))
    summary = build_summary(records, draws=40)
    got = summary["tasks"]["stacking"]["evaluation"]["test_cat"]["reference_protocol"]
    assert got == reference_protocol_ap(report, "test_cat", 0, 4, draws=40)
    assert got["used"] == 3 and got["trials"] == 6
    assert summary["tasks"]["placement"]["evaluation"]["test_cat"]["reference_protocol"] is None
    table = reference_protocol_table(summary)
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): [c.strip() for c in line.split("|")[3:-1]]
            for line in table.splitlines()[2:] if line.startswith("|")}
    every = summary["tasks"]["stacking"]["evaluation"]["test_cat"]["methods"]
    for method in ("ours", "b-bbox"):
        lo, hi = got["methods"][method]["interval"]
        assert rows[("test_cat", method)] == [f"{100 * every[method]['ap']:.1f}",
                                              f"{100 * got['methods'][method]['ap']:.1f}",
                                              f"{100 * lo:.1f} .. {100 * hi:.1f}"]
    assert "`test_cat`: 3 of 3 scenes" in table
    # with the reports, the "every trial" AP is the report's own (the comparison table's), unrounded
    ours_ap = next(r for r in report["runs"] if r["method"] == "ours")["metrics"]["test_cat"]["ap"]
    assert f"| test_cat | ours | {100 * ours_ap:.1f} | " in reference_protocol_table(summary, [report])
    # without a way to tell the scenes apart there is no protocol, and no table
    split.joinpath("manifest.json").write_text(json.dumps({"trials": 12, "positives": 6, "scans": 3}))
    summary = build_summary(records, draws=10)
    assert summary["tasks"]["stacking"]["evaluation"]["test_cat"]["reference_protocol"] is None
    assert reference_protocol_table(summary) is None
