"""``python -m o2o_core.benchmarks.inference_micro`` runs and its fast forms agree with the plain ones (no timing asserts)."""

import json

from o2o_core import native
from o2o_core.benchmarks.inference_micro import main


def test_micro_bench_prints_agreeing_figures(capsys):
    assert main(["--repeats", "1"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for dtype in ("fp32", "bf16"):
        assert result[f"encode_{dtype}_plain_ms"] > 0 and result[f"encode_{dtype}_inference_form_ms"] > 0
    assert result["encode_max_abs_diff_fp32"] < 1e-5
    assert result["encode_max_abs_diff_bf16"] < 0.05         # bf16 rounding of the features
    if native.load() is not None:
        assert result["knn_same"] is True and result["kernel_points"] == 1000 * 1000
        assert result["knn_scalar_ms"] > 0 and result["knn_vector_ms"] > 0
