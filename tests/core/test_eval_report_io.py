"""o2o_core.evaluation.report: the one reader and writer of evaluation reports, plain and gzip'd."""

from __future__ import annotations

import gzip
import json

import pytest

from o2o_core import cli
from o2o_core.evaluation.report import (
    load_reports,
    read_report,
    report_bytes,
    report_json,
    write_report,
)

REPORT = {"task": "fitting", "threshold": 0.5,
          "splits": {"test_cat": {"trials": 4, "positives": 2}},
          "runs": [{"method": "ours", "run": "runs/fitting-ours", "step": 10,
                    "metrics": {"test_cat": {"ap": 0.75, "f_score": 0.5, "count": 4, "positives": 2}},
                    "per_trial": {"test_cat": {"trial": [0, 1, 2, 3], "label": [1, 0, 1, 0],
                                               "score": [0.9, 0.8, 0.3, 0.1]}}}]}


def test_a_gzipped_report_reads_like_the_plain_one(tmp_path):
    plain = write_report(REPORT, tmp_path / "fitting.json")
    packed = write_report(REPORT, tmp_path / "fitting.json.gz")
    assert plain.read_text() == report_json(REPORT)
    assert gzip.decompress(packed.read_bytes()).decode() == report_json(REPORT)
    assert read_report(plain) == read_report(packed) == REPORT
    assert load_reports([packed, plain]) == [REPORT, REPORT]


def test_gzip_bytes_carry_no_name_or_time_so_equal_reports_give_equal_bytes(tmp_path):
    first = write_report(REPORT, tmp_path / "a.json.gz").read_bytes()
    second = write_report(json.loads(json.dumps(REPORT)), tmp_path / "b.json.gz").read_bytes()
    assert first == second == report_bytes(REPORT, gzipped=True)
    assert first[4:8] == b"\0\0\0\0"                     # gzip header: mtime 0


def test_the_reader_names_the_file_it_refuses(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.json"):
        read_report(tmp_path / "missing.json")
    fake_gz = tmp_path / "plain-text.json.gz"
    fake_gz.write_text(report_json(REPORT))              # named .gz, not gzip'd
    with pytest.raises(ValueError, match="plain-text.json.gz is not a JSON report"):
        read_report(fake_gz)
    broken = tmp_path / "broken.json"
    broken.write_text("{\"task\": ")
    with pytest.raises(ValueError, match="broken.json is not a JSON report"):
        read_report(broken)
    other = tmp_path / "other.json.gz"
    other.write_bytes(gzip.compress(b'{"runs": []}'))     # JSON, gzip'd, but no task
    with pytest.raises(ValueError, match="other.json.gz is not an o2o eval report"):
        read_report(other)


def test_an_interrupted_write_keeps_the_report_that_was_there(tmp_path, monkeypatch):
    path = write_report(REPORT, tmp_path / "r.json")
    before = path.read_bytes()

    def fail(self, data):
        raise OSError("disk full")

    monkeypatch.setattr(type(path), "write_bytes", fail)
    with pytest.raises(OSError):
        write_report({**REPORT, "task": "pushing"}, path)
    assert path.read_bytes() == before


def test_o2o_eval_tables_a_gzipped_report(tmp_path, capsys):
    packed = write_report(REPORT, tmp_path / "fitting.json.gz")
    assert cli.main(["eval", "--from-reports", str(packed), "--reference-rate", "0.5"]) == 0
    assert "| fitting | Ours | n/a / 50.0 | n/a / 75.0 |" in capsys.readouterr().out
