"""``o2o assets gallery | export | bench`` on small inputs."""

import json

import numpy as np
import pytest

from o2o_core.cli import main


def test_gallery_writes_a_png_with_every_tile(tmp_path):
    from PIL import Image
    out = tmp_path / "g.png"
    assert main(["assets", "gallery", "--category", "mug,cabinet", "--count", "2", "--tile", "64",
                 "--columns", "2", "--out", str(out), "--quiet"]) == 0
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[1] == 128 and img.shape[0] > 2 * 64
    tiles = [img[28 + r * 94: 28 + r * 94 + 64, c * 64:(c + 1) * 64] for r in range(2) for c in range(2)]
    assert all((t < 240).any(axis=2).mean() > 0.05 for t in tiles)       # something drawn in each tile


def test_export_writes_urdf_and_description(tmp_path):
    assert main(["assets", "export", "--category", "refrigerator", "--index", "1", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "refrigerator-0001-s0"
    info = json.loads((folder / "asset.json").read_text())
    assert info["kind"] == "articulated" and info["parts"][0]["role"] == "body"
    assert (folder / "refrigerator-0001-s0.urdf").is_file() and (folder / "refrigerator-0001-s0_collision.urdf").is_file()
    assert main(["assets", "export", "--category", "can", "--index", "0", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "can-0000-s0" / "visual.obj").is_file()


def test_bench_reports_medians(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["assets", "bench", "--count", "2", "--category", "box,table", "--quiet", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["median_ms"]) == {"box", "table"} and result["median_ms_items"] > 0


def test_bad_category_is_one_clear_error(capsys):
    assert main(["assets", "gallery", "--category", "teapot", "--out", "x.png"]) == 2
    assert "unknown category 'teapot'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["assets", "export", "--category", "mug"])          # --index and --out are required


def test_check_sweep_passes_on_a_few_instances(capsys):
    assert main(["assets", "check", "--count", "1", "--category", "can,safe", "--quiet"]) == 0
    assert "0 failures" in capsys.readouterr().out
