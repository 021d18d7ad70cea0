"""``o2o eval --by-category``: per-category AP tables from reports, a note for a report without categories."""

from helpers.results_fixtures import make_run

from o2o_core import cli


def test_by_category_tables_for_a_report_with_categories_and_a_note_for_one_without(tmp_path, capsys):
    make_run(tmp_path)                   # placement's report records categories, fitting's does not
    reports = [str(tmp_path / "runs" / "eval" / f"{task}.json") for task in ("placement", "fitting")]
    assert cli.main(["eval", "--from-reports", *reports, "--by-category"]) == 0
    out, err = capsys.readouterr()
    assert out.count("AP by category, placement `") == 2 and "AP by category, fitting" not in out
    # one column per run of the report, in its order; b-3branch of another step is a run too
    assert "| role | category | trials | positives | ours AP (%) | b-posnor AP (%) | b-bbox AP (%) |" in out
    assert "| scene | safe |" in out and "| object | mug |" in out
    assert "the fitting report records no trial categories" in err and "placement report" not in err
