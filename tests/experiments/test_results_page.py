"""experiments.results_page renders docs/RESULTS.md whole from records, weights and a template."""

import json
import re
from pathlib import Path

import pytest
from helpers.results_fixtures import STOPS, make_run

from experiments.records_io import Records, copy_records
from experiments.results_page import main, render, sections, shipped
from experiments.run_status import task_targets
from experiments.summary import build_summary
from o2o_core.evaluation.report import PAPER_AP, PAPER_TABLE
from o2o_core.tasks import TASK_NAMES
from o2o_core.training.convergence import ConvergenceRule

REPO = Path(__file__).resolve().parents[2]
PLACEHOLDERS = ("status", "comparison", "verdict", "categories", "ablation", "ablation_margins", "paper",
                "paper_gap", "figures", "shipped", "data", "training", "curves", "curve_figures", "earlier")


@pytest.fixture
def records(tmp_path):
    make_run(tmp_path / "run")
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs",
                 tmp_path / "records")
    return Records.at(tmp_path / "records")


def _sections(records, tmp_path, earlier=None, weights=None):
    return sections(records, weights or tmp_path / "no-weights", tmp_path, tmp_path, earlier,
                    task_targets("20000"), task_targets("1000"),
                    ConvergenceRule(min_steps=500))


def _template() -> str:
    return "\n\n".join(f"## {name}\n\n{{{{{name}}}}}" for name in PLACEHOLDERS)


def test_committed_results_page_is_the_rendering_of_the_committed_files(capsys):
    """docs/RESULTS.md must be what the renderer makes of the committed template, records and
    weights: a records commit that forgets to re-render the page fails here."""
    code = main(["--records", str(REPO / "experiments/records"), "--weights", str(REPO / "o2o_core/weights"),
                 "--results-dir", str(REPO / "docs/results"), "--template", str(REPO / "docs/RESULTS.template.md"),
                 "--earlier", str(REPO / "docs/RESULTS.earlier.md"), "--out", str(REPO / "docs/RESULTS.md"),
                 "--check"])
    assert code == 0, "docs/RESULTS.md is stale; run experiments/pipeline.sh page\n" + capsys.readouterr().out


def test_check_reports_a_stale_page_with_a_diff(records, tmp_path, capsys):
    template = tmp_path / "template.md"
    template.write_text("# Results\n\n{{data}}\n")
    out = tmp_path / "RESULTS.md"
    args = ["--records", str(tmp_path / "records"), "--template", str(template), "--out", str(out),
            "--weights", str(tmp_path), "--earlier", str(tmp_path / "none.md")]
    assert main(args) == 0
    assert main([*args, "--check"]) == 0
    out.write_text(out.read_text().replace("| placement | train_cat_train_shape", "| placement | edited", 1))
    capsys.readouterr()
    assert main([*args, "--check"]) == 1
    assert "+| placement | train_cat_train_shape" in capsys.readouterr().out


def test_verdict_counts_the_cells_from_the_margins(records, tmp_path):
    summary = build_summary(records)
    margins = [summary["tasks"][t]["evaluation"][s]["ours_vs_best_other"]
               for t in STOPS for s in summary["tasks"][t]["evaluation"]]
    best = sum(m["margin_points"] > 0 for m in margins)
    resolved = sum(m["interval_points"][0] > 0 for m in margins)
    page = render(_template(), _sections(records, tmp_path))
    assert f"`ours` has the best AP in **{best} of {len(margins)}** evaluated cells" in page
    assert f"excludes 0 in {resolved} of them" in page
    assert f"**not met** ({len(margins)} of 8 cells compared)" in page
    for task in STOPS:                                       # the paper-gap rows use the paper's AP
        m = summary["tasks"][task]["evaluation"]["test_cat"]["ours_vs_best_other"]
        ours, paper = 100 * m["ours_ap"], PAPER_AP[task][1]
        assert f"| {task} | test_cat | {ours:.1f} | {paper:.1f} | {ours - paper:+.1f} |" in page


def test_paper_anchors_are_the_paper_tables_ours_rows():
    assert PAPER_AP == {t: PAPER_TABLE[t]["ours"][1] for t in PAPER_TABLE}
    assert PAPER_AP["placement"] == (91.1, 95.2) and PAPER_TABLE["stacking"]["b-3branch"] == ((87.3, 84.8),
                                                                                             (90.8, 88.2))


def test_a_section_with_nothing_to_show_drops_its_heading_block_but_not_its_neighbours():
    template = ("# Page\n\nintro\n\n## Comparison\n\nexplains the table\n\n{{comparison}}\n\n"
                "### Verdict\n\n{{verdict}}\n\n```bash\n# a shell comment, not a heading\n```\n\n"
                "## Data\n\n{{data}}\n")
    page = render(template, {"comparison": None, "verdict": "V", "data": "D"})
    assert "## Comparison" not in page and "explains the table" not in page
    assert "### Verdict" not in page and "a shell comment" not in page     # inside the dropped block
    assert "## Data\n\nD" in page and "intro" in page
    page = render(template, {"comparison": "C", "verdict": None, "data": "D"})
    assert "## Comparison\n\nexplains the table\n\nC" in page
    assert "### Verdict" not in page and "a shell comment" not in page and "## Data" in page


def test_an_unknown_placeholder_is_an_error(records, tmp_path, capsys):
    with pytest.raises(ValueError, match=r"line 3: unknown section \{\{tabels\}\}"):
        render("# Page\n\n{{tabels}}\n", {"data": "D"})
    template = tmp_path / "template.md"
    template.write_text("# Page\n\n{{tabels}}\n")
    assert main(["--records", str(tmp_path / "records"), "--template", str(template),
                 "--out", str(tmp_path / "out.md")]) == 2
    assert "unknown section" in capsys.readouterr().err and not (tmp_path / "out.md").exists()


def test_the_earlier_runs_tables_stay_until_every_method_is_evaluated_on_every_task(records, tmp_path):
    earlier = tmp_path / "earlier.md"
    earlier.write_text("## The earlier, smaller run (step 500)\n\nold tables\n")
    parts = _sections(records, tmp_path, earlier)
    assert parts["earlier"].endswith("old tables")
    assert "2 of 4 tasks evaluated (placement, fitting; with all five methods: fitting)" in parts["status"]
    assert "#the-earlier-smaller-run-step-500" in parts["status"]
    fitting = json.loads((records.reports / "fitting.json").read_text())   # all five methods at 900
    todo = [t for t in TASK_NAMES if t != "fitting"]
    for i, task in enumerate(todo):                         # a complete report for every task
        for kind in ("data", "data-eval"):
            for split_dir in (records.data.parent / kind / "fitting").iterdir():
                dest = records.data.parent / kind / task / split_dir.name
                dest.mkdir(parents=True, exist_ok=True)
                (dest / "manifest.json").write_text((split_dir / "manifest.json").read_text())
        (records.reports / f"{task}.json").write_text(json.dumps({**fitting, "task": task}))
        for method in ("ours", "b-posnor", "b-bbox", "b-3branch", "ablated"):
            run = records.run_dir(task, method)
            run.mkdir(parents=True, exist_ok=True)
            for name in ("log.csv", "checkpoint.json"):
                (run / name).write_text((records.run_dir("fitting", method) / name).read_text())
        if i < len(todo) - 1:                               # a task still incomplete: kept
            assert _sections(records, tmp_path, earlier)["earlier"]
    parts = _sections(records, tmp_path, earlier)
    assert parts["earlier"] == ""
    assert parts["status"].startswith("**The paper-scale run is complete**")
    short = {**fitting, "task": "stacking", "runs": [r for r in fitting["runs"] if r["method"] != "ablated"]}
    (records.reports / "stacking.json").write_text(json.dumps(short))   # every task reported, one method short
    assert _sections(records, tmp_path, earlier)["earlier"]
    assert "#the-earlier" not in parts["status"]
    commands = "## Commands\n\n```bash\no2o datagen --task placement\n```\n\n{{earlier}}\n"
    page = render(commands, parts)                          # the section the placeholder ends stays
    assert "## Commands" in page and "o2o datagen --task placement" in page and "{{earlier}}" not in page


def test_nothing_evaluated_drops_the_result_sections(tmp_path):
    split = tmp_path / "records" / "data" / "placement" / "train_cat_train_shape"
    split.mkdir(parents=True)
    split.joinpath("manifest.json").write_text(json.dumps({"trials": 200, "positives": 30, "scenes": 10}))
    parts = _sections(Records.at(tmp_path / "records"), tmp_path)
    for name in ("comparison", "verdict", "ablation", "ablation_margins", "paper_gap", "training", "curves",
                 "curve_figures"):
        assert parts[name] is None, name
    assert "| placement | train_cat_train_shape | training | 200 | 30 |" in parts["data"]
    assert "0 of 4 tasks evaluated" in parts["status"] and "training `train_cat_train_shape` 200 / 30" in parts["status"]


def test_shipped_weights_say_whether_they_are_this_runs(records, tmp_path):
    weights = tmp_path / "weights"
    weights.mkdir()
    run = records.run_dir("placement", "ours") / "checkpoint.json"
    run.write_text(json.dumps({**json.loads(run.read_text()), "data_digest": "d1"}))
    evaluation = {"train_cat_test_shape": {"ap": 0.912, "f_score": 0.8}, "test_cat": {"ap": 0.5, "f_score": 0.25}}
    for task, step, digest in (("placement", STOPS["placement"], "d1"), ("fitting", STOPS["fitting"], "other")):
        (weights / f"{task}.json").write_text(json.dumps({
            "data_digest": digest, "num_parameters": 1787137, "weights_file": f"{task}.safetensors",
            "extra": {"step": step, "data": {"trials": 44500, "positives": 21631}, "evaluation": evaluation}}))
        (weights / f"{task}.safetensors").write_bytes(b"\0" * 2**20)
    table = shipped(records, weights)
    assert "| placement | 600 | 44500 | 21631 | 80.0 / 25.0 | 91.2 / 50.0 | 91.1 / 95.2 | this run |" in table
    assert "| fitting | 900 | 44500 | 21631 | 80.0 / 25.0 | 91.2 / 50.0 | 80.1 / 86.3 | the earlier run |" in table
    assert "Size: 2.0 MiB in all; 1.79 M float32 parameters per task." in table
    assert "stacking" not in table


def test_shipped_weights_scored_on_this_runs_splits_stand_next_to_ours(records, tmp_path):
    """Where the records hold the shipped weights scored on this run's evaluation splits
    (eval/shipped/<task>-<sha12>.json), the section shows those scores and ours' AP beside them;
    a scoring of other weights (another sha256) is not theirs and shows nothing."""
    weights = tmp_path / "weights"
    weights.mkdir()
    sha = "ab" * 32
    (weights / "fitting.json").write_text(json.dumps({
        "weights_sha256": sha, "num_parameters": 1787137, "weights_file": "fitting.safetensors",
        "extra": {"step": 500, "data": {"trials": 3000, "positives": 365}, "evaluation": {}}}))
    (weights / "fitting.safetensors").write_bytes(b"\0" * 1024)
    summary = build_summary(records)
    assert "score-shipped" not in shipped(records, weights, summary)
    evaluation = summary["tasks"]["fitting"]["evaluation"]
    ours = {s: evaluation[s]["methods"]["ours"] for s in ("train_cat_test_shape", "test_cat")}
    trials = {s: {"count": o["trials"], "positives": o["positives"]} for s, o in ours.items()}
    # above ours on the held-out shapes, below it on the held-out categories: `ship` keeps them
    metrics = {"train_cat_test_shape": {"ap": ours["train_cat_test_shape"]["ap"] + 0.001, "f_score": 0.503},
               "test_cat": {"ap": ours["test_cat"]["ap"] - 0.001, "f_score": 0.109}}
    scored = tmp_path / "records" / "eval" / "shipped" / f"fitting-{sha[:12]}.json"
    scored.parent.mkdir(parents=True)

    def score(metrics):
        metrics = {s: {**m, **trials[s]} for s, m in metrics.items()}
        scored.write_text(json.dumps({"task": "fitting", "runs": [{"weights_sha256": sha, "step": 500,
                                                                    "metrics": metrics}]}))
        return shipped(records, weights, summary)

    table = score(metrics)
    pair = " / ".join(f"{100 * ours[s]['ap']:.1f}" for s in ("train_cat_test_shape", "test_cat"))
    assert "`experiments/pipeline.sh score-shipped`" in table
    assert f"| fitting | `{sha[:12]}` | 500 | 50.3 / 10.9 | " in table
    assert f" | {pair} | these stay: ours' AP is not higher on both |" in table
    # below ours on both splits: `ship` would put ours in their place
    table = score({s: {**m, "ap": ours[s]["ap"] - 0.001} for s, m in metrics.items()})
    assert f" | {pair} | ours replaces them: its AP is higher on both |" in table
    scored.write_text(json.dumps({"task": "fitting", "runs": [{"weights_sha256": "cd" * 32, "step": 500,
                                                                "metrics": metrics}]}))
    assert "score-shipped" not in shipped(records, weights, summary)


def test_the_templates_datagen_commands_are_what_the_pipeline_runs(tmp_path):
    """The Commands section shows placement's datagen lines; the pipeline, with `o2o` replaced
    by echo, must print the same lines (sizes, seeds and flags cannot drift apart)."""
    import os
    import subprocess

    env = {**os.environ, "O2O": "echo o2o", "DATA": "data", "EVAL_DATA": "data-eval", "RUNS": str(tmp_path)}
    for name in ("WORKERS", "TRAIN_POSITIVES", "EVAL_POSITIVES", "VAL_POSITIVES"):
        env.pop(name, None)
    done = subprocess.run(["bash", str(REPO / "experiments" / "pipeline.sh"), "data", "placement"], env=env,
                          capture_output=True, text=True, timeout=60, check=True)
    printed = [line for line in done.stdout.splitlines() if line.startswith("o2o datagen")]
    shown = [line for line in (REPO / "docs" / "RESULTS.template.md").read_text().splitlines()
             if line.startswith("o2o datagen --task placement")]
    assert len(printed) == 4 and shown == printed


def test_ours_evaluation_figures_reach_the_records_and_the_page(tmp_path):
    make_run(tmp_path / "run")
    figures = tmp_path / "run" / "runs" / "figures"
    for method in ("ours", "b-bbox"):                       # only ours' figures are kept
        for name in ("heatmaps-test_cat.png", "sensitivity-train_cat_test_shape.png"):
            path = figures / f"placement-{method}" / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"\x89PNG" + method.encode())
    root = tmp_path / "docs" / "results" / "records"
    copy_records(tmp_path / "run" / "data", tmp_path / "run" / "data-eval", tmp_path / "run" / "runs", root)
    kept = sorted(p.relative_to(root).as_posix() for p in (root / "figures").rglob("*.png"))
    assert kept == ["figures/placement-ours/heatmaps-test_cat.png",
                    "figures/placement-ours/sensitivity-train_cat_test_shape.png"]
    parts = sections(Records.at(root), tmp_path, tmp_path, tmp_path / "docs", None, task_targets("20000"),
                     task_targets("1000"), ConvergenceRule())
    assert "| placement |  | ![](results/records/figures/placement-ours/heatmaps-test_cat.png) |" in parts["figures"]
    assert "[placement, `train_cat_test_shape`](results/records/figures/placement-ours/sensitivity-" in parts["figures"]
    assert "fitting" not in parts["figures"]
    empty = tmp_path / "empty"
    (empty / "data").mkdir(parents=True)
    assert sections(Records.at(empty), tmp_path, tmp_path, tmp_path, None, task_targets("1"), task_targets("1"),
                    ConvergenceRule())["figures"] is None


def test_scale_reads_counts_steps_and_preset_from_the_records(records, tmp_path):
    parts = _sections(records, tmp_path)
    assert "| positive trials per task (training) | >= 20,000" in parts["scale"]
    assert "| 460 - 490 |" in parts["scale"]                      # 400 + stop // 10 per task
    assert "batch 32, 600 - 900 steps" in parts["scale"] and "| `small` preset |" in parts["scale"]
    assert "| evaluation trials per split | not stated | 1,000 |" in parts["scale"]


def test_a_report_of_ours_alone_shows_its_row_and_the_paper_gap_but_no_margins(records, tmp_path):
    """Right after ours converges the report holds ours only: no margin table may be printed
    empty, and ours' AP against the paper's must still show."""
    report = json.loads((records.reports / "placement.json").read_text())
    (records.reports / "placement.json").write_text(json.dumps(
        {**report, "runs": [r for r in report["runs"] if r["method"] == "ours"]}))
    (records.reports / "fitting.json").unlink()
    parts = _sections(records, tmp_path)
    assert parts["verdict"] is None and parts["ablation"] is None and parts["ablation_margins"] is None
    assert "| placement | Ours |" in parts["comparison"] and "B-Bbox" not in parts["comparison"]
    ours = next(r for r in report["runs"] if r["method"] == "ours")["metrics"]["test_cat"]["ap"]
    assert f"| placement | test_cat | {100 * ours:.1f} | 95.2 |" in parts["paper_gap"]
    assert "fitting" not in parts["paper_gap"]


def test_the_status_names_the_finished_splits_short_of_their_positives(tmp_path):
    """A finished split below its target is named with its counts; one still generating, or
    one at its target, is not."""
    def split(root, task, name, trials, positives, complete=True):
        path = tmp_path / "records" / root / task / name
        path.mkdir(parents=True)
        path.joinpath("manifest.json").write_text(json.dumps(
            {"trials": trials, "positives": positives, "scenes": trials // 10, "complete": complete}))

    split("data-eval", "stacking", "test_cat", 13800, 870)                      # stopped by its cap
    split("data-eval", "stacking", "train_cat_test_shape", 9700, 1133)          # reached 1000
    split("data-eval", "pushing", "test_cat", 15000, 240, complete=False)       # still generating
    split("data", "fitting", "train_cat_test_shape", 1200, 197)                 # validation: no target
    status = _sections(Records.at(tmp_path / "records"), tmp_path)["status"]
    assert "Finished short of their positives" in status
    assert "stacking `test_cat` (870 of 1000 in 13800 trials)" in status
    assert "train_cat_test_shape` (1133" not in status and "pushing `test_cat` (" not in status
    assert "fitting `train_cat_test_shape` (" not in status
    (tmp_path / "records" / "data-eval" / "stacking" / "test_cat" / "manifest.json").write_text(json.dumps(
        {"trials": 20000, "positives": 1000, "scenes": 2000, "complete": True}))
    assert "Finished short" not in _sections(Records.at(tmp_path / "records"), tmp_path)["status"]


def test_methods_the_budget_cut_do_not_keep_a_task_incomplete(records, tmp_path):
    """Placement's report holds b-3branch at another step only: incomplete, unless the run's
    budget cut b-3branch for placement; the status and the verdict then name the cut."""
    from experiments.results_page import complete_tasks, verdict

    summary = build_summary(records, 200, 0)
    assert complete_tasks(summary) == ["fitting"]
    cut = {t: () for t in TASK_NAMES} | {"placement": ("b-3branch",)}
    assert complete_tasks(summary, cut) == ["placement", "fitting"]
    parts = sections(records, tmp_path / "no-weights", tmp_path, tmp_path, None, task_targets("20000"),
                     task_targets("1000"), ConvergenceRule(min_steps=500), cut=cut)
    assert "with all its methods: placement, fitting" in parts["status"]
    assert "Cut by the budget: placement's b-3branch." in parts["status"]
    assert re.search(r"b-3branch 600 \(\d+\.\d, cut\)", parts["status"])
    lone = {t: () for t in TASK_NAMES} | {"fitting": ("b-posnor", "b-bbox", "b-3branch", "ablated")}
    assert ("fitting has no other method: the budget cut fitting's b-posnor, b-bbox, b-3branch and ablated"
            in verdict(summary, lone))
    assert "no other method" not in verdict(summary, cut)


def _write_val_log(run: Path, points: dict[int, float | None]) -> None:
    """A log.csv of ``{step: val_ap or None}`` (None: a row without validation)."""
    run.mkdir(parents=True, exist_ok=True)
    rows = ["step,wall_s,loss,samples_per_s,val_ap"] + [f"{s},{s / 10},0.5,20.0,{'' if ap is None else ap}"
                                                        for s, ap in points.items()]
    (run / "log.csv").write_text("\n".join(rows) + "\n")


def test_cut_methods_validation_ap_at_the_table_step_follows_the_verdict(records, tmp_path):
    """A cut method that trained to the table step shows its validation AP there and its mean
    over the last 3 evaluations, next to ours'; one that stopped short of the table step, or
    has no log, is left out, and a task without a cut shows nothing.  The counts compare each
    column on its own: a method above ours at the step can be below it smoothed."""
    from experiments.results_page import cut_validation

    root = tmp_path / "records"
    runs = {"ours": {300: 0.5, 600: 0.5, 900: 0.2, 950: None},      # table step 900
            "b-posnor": {300: 0.1, 600: 0.1, 900: 0.19},          # below ours both ways
            "b-bbox": {300: 0.3, 600: 0.3, 900: 0.3},             # above at the step, below smoothed
            "b-3branch": {300: 0.9, 600: 0.9}}                    # short of the table step
    for method, points in runs.items():
        _write_val_log(root / "runs" / f"fitting-{method}", points)
    (root / "runs" / "fitting-ablated" / "log.csv").unlink()
    cut = {t: () for t in TASK_NAMES} | {"fitting": ("b-posnor", "b-bbox", "b-3branch", "ablated")}
    text = cut_validation(Records.at(root), cut)
    assert "Fitting's cut methods trained to its table step (900)" in text
    assert "ours 20.0 (40.0); b-posnor 19.0 (13.0), b-bbox 30.0 (30.0)." in text
    assert "1 of the 2 are above ours at the table step, 0 over the last 3 evaluations" in text
    assert "b-3branch" not in text and "ablated" not in text
    assert cut_validation(Records.at(root), {t: () for t in TASK_NAMES}) is None
    assert cut_validation(Records.at(root), None) is None
    parts = sections(Records.at(root), tmp_path / "no-weights", tmp_path, tmp_path, None, task_targets("20000"),
                     task_targets("1000"), ConvergenceRule(min_steps=500), cut=cut)
    assert parts["verdict"].endswith(text)


def test_the_planner_section_comes_from_the_stored_suggestion_run(tmp_path):
    from experiments.results_page import planner

    assert planner(tmp_path, tmp_path) is None                  # no run on record: the block is dropped
    stored = REPO / "docs/results/eval_suggestions.json"
    (tmp_path / "eval_suggestions.json").write_text(stored.read_text())
    text = planner(tmp_path, tmp_path)
    assert "| `ours` |" in text and "success@1" in text and "eval_suggestions.json" in text
    assert "![" not in text                                     # no figure stored beside it
    (tmp_path / "eval_suggestions.png").write_bytes(b"")
    assert planner(tmp_path, tmp_path).endswith("(eval_suggestions.png)")


def test_the_recipe_ablation_renders_each_tasks_comparison_in_task_order(records, tmp_path):
    assert _sections(records, tmp_path)["recipe_ablation"] is None          # none on record: dropped
    folder = records.runs.parent / "recipe_ab"
    folder.mkdir()

    def result(task, margin):
        seeds = {"0": {"trials": 100, "ap": 80.0 + margin, "auc": 85.0}}
        pooled = {"seeds": [0], "ap": {"margin": margin, "interval": [margin - 1, margin + 1]},
                  "auc": {"margin": 0.5, "interval": [-0.5, 1.5]}, "verdict": "adopt" if margin > 1 else "no gain shown"}
        return {"task": task, "split": "train_cat_test_shape", "reference": "before", "steps": 4000,
                "positives": 40, "trials": 100,
                "arms": {"before": {"flags": [], "seeds": {"0": {"trials": 100, "ap": 80.0, "auc": 84.5}}},
                         "now": {"flags": ["--sampler", "natural"], "seeds": seeds, "pooled": pooled}}}

    folder.joinpath("pushing.json").write_text(json.dumps(result("pushing", 3.0)))
    folder.joinpath("placement.json").write_text(json.dumps(result("placement", 0.5)))
    text = _sections(records, tmp_path)["recipe_ablation"]
    assert text.index("placement, held-out shapes") < text.index("pushing, held-out shapes")
    assert "| now | 0 | 83.0 | 85.0 | +3.0 [+2.0, +4.0] | +0.5 [-0.5, +1.5] | adopt |" in text
    assert "| now | 0 | 80.5 | 85.0 | +0.5 [-0.5, +1.5] | +0.5 [-0.5, +1.5] | no gain shown |" in text
