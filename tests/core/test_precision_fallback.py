"""bf16 on a CPU without native bf16 falls back to fp32 with one warning (simulated CPUs).

The decision is ``o2o_core.platform.cpu_features.resolve_cpu_dtype``; these tests check that the
Predictor, ``o2o predict --bf16`` and the node's diagnostics follow it.
"""

import warnings

import numpy as np
import pytest
import torch

from o2o_core.benchmarks.inference import TINY
from o2o_core.benchmarks.random_model import randomised_model
from o2o_core.benchmarks.scene import mug_cloud, table_scan
from o2o_core.cli import main
from o2o_core.inference import Predictor
from o2o_core.platform.cpu_features import CpuFeatures, cpu_features

NATIVE_BF16 = CpuFeatures(model="Simulated Xeon (AMX)", machine="x86_64",
                          flags=frozenset({"avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"}))
NO_BF16 = CpuFeatures(model="Simulated EPYC Zen 1", machine="x86_64", flags=frozenset({"avx2", "fma"}))


@pytest.fixture(scope="module")
def model():
    return randomised_model("ours", TINY, "placement", seed=1)


def test_bf16_on_a_cpu_without_native_bf16_runs_fp32_with_one_warning(model):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pred = Predictor(model, device="cpu", dtype="bf16", features=NO_BF16)
    assert (pred.dtype, pred.requested_dtype) == ("fp32", "bf16")
    assert "Simulated EPYC Zen 1" in pred.dtype_warning and "fp32" in pred.dtype_warning
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == [pred.dtype_warning]
    assert pred.scorer.compute_dtype == torch.float32
    # the fallback is the fp32 path itself: same heatmap
    xyz, normals = table_scan(TINY.n_scene, items=2, seed=3, dense=20000)
    obj = mug_cloud(TINY.n_object)
    fp32 = Predictor(model, device="cpu", dtype="fp32", features=NO_BF16)
    np.testing.assert_array_equal(pred.predict(xyz, obj, scene_normals=normals).heatmap,
                                  fp32.predict(xyz, obj, scene_normals=normals).heatmap)


def test_bf16_stays_bf16_where_the_cpu_has_it_or_when_forced(model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all
        native = Predictor(model, device="cpu", dtype="bf16", features=NATIVE_BF16)
        forced = Predictor(model, device="cpu", dtype="bf16", features=NO_BF16, emulated_bf16=True)
        plain = Predictor(model, device="cpu", dtype="fp32", features=NO_BF16)
    for pred in (native, forced):
        assert pred.dtype == "bf16" and pred.dtype_warning is None
        assert pred.scorer.compute_dtype == torch.bfloat16
    assert plain.dtype == "fp32" and plain.dtype_warning is None
    with pytest.raises(ValueError, match="unknown dtype"):
        Predictor(model, device="cpu", dtype="fp16")


def test_predict_cli_bf16_reports_the_dtype_used(tmp_path, model, capsys):
    from o2o_core.io import write_ply
    from o2o_core.models.checkpoint import save_checkpoint

    xyz, normals = table_scan(TINY.n_scene, items=2, seed=3, dense=20000)
    write_ply(tmp_path / "scene.ply", xyz, normals=normals)
    write_ply(tmp_path / "object.ply", mug_cloud(TINY.n_object))
    save_checkpoint(tmp_path / "ckpt", model, extra={})
    code = main(["predict", "--task", "placement", "--scene", str(tmp_path / "scene.ply"),
                 "--object", str(tmp_path / "object.ply"), "--weights", str(tmp_path / "ckpt.safetensors"),
                 "--out", str(tmp_path / "heat.png"), "--device", "cpu", "--bf16"])
    captured = capsys.readouterr()
    assert code == 0
    if cpu_features().native_bf16:
        assert ", bf16, " in captured.out and "warning" not in captured.err
    else:  # this CPU would emulate bf16: fp32, one warning line
        assert ", fp32, " in captured.out
        assert captured.err.count("no native bf16") == 1 and "RuntimeWarning" not in captured.err


def test_diagnostics_carry_the_dtype_and_the_fallback():
    pytest.importorskip("diagnostic_msgs.msg")
    from o2o_afford_ros.diagnostics import NodeStats, diagnostic_array

    stats = NodeStats().snapshot()
    info = dict(task="placement", device="cpu", model_id="m", trigger="both", has_object=True,
                dtype="fp32", dtype_fallback="bf16 requested but ...")
    values = {kv.key: kv.value for kv in diagnostic_array(None, "/n", stats, info).status[0].values}
    assert values["dtype"] == "fp32" and values["dtype_fallback"].startswith("bf16 requested")
    info.update(dtype="bf16", dtype_fallback="")
    values = {kv.key: kv.value for kv in diagnostic_array(None, "/n", stats, info).status[0].values}
    assert values["dtype"] == "bf16" and values["dtype_fallback"] == ""
