"""End to end with the real placement environment: o2o datagen -> shards -> TrialDataset -> show-trial."""

import numpy as np
import pytest

from o2o_core.data import TrialDataset
from o2o_core.tasks import task_masks

pytestmark = pytest.mark.slow


def test_placement_generation_end_to_end(tmp_path):
    from sim_datagen.commands.show_trial import acting_clouds
    from sim_datagen.generation import GenerationConfig, generate
    from sim_datagen.generation.amortisation import measure_amortisation

    cfg = GenerationConfig(task="placement", split="train_cat_train_shape", trials=12, out=str(tmp_path),
                           workers=1, trials_per_shard=6, trials_per_scene=6, n_points=2048, object_points=256,
                           camera={"backend": "open3d", "width": 224, "height": 224})
    manifest = generate(cfg, show_progress=False)
    ds = TrialDataset(cfg.split_dir)
    assert len(ds) == manifest["trials"] == 12
    assert manifest["positives"] + manifest["negatives"] == 12 == int(ds.labels.sum()) + int((ds.labels == 0).sum())
    assert sum(v["trials"] for v in manifest["scene_categories"].values()) == 12
    for key in ("build", "settle", "scan", "simulate"):
        assert manifest["seconds"][key] > 0
    for i in range(len(ds)):
        s = ds[i]
        assert s["scene_xyz"].shape == (2048, 3) and s["object_xyz"].shape == (256, 3)
        _, pos = task_masks("placement", s["scene_xyz"], s["scene_normals"])
        assert (s["possible"] != pos).mean() < 0.005     # stored masks = the task's rule (normals kept as f2)
        assert s["possible"][s["point_index"]] and s["applicable"].all()
        lo, hi = s["object_xyz"].min(0), s["object_xyz"].max(0)
        np.testing.assert_allclose((lo + hi) / 2, 0, atol=1e-4)            # box-centred
        meta = ds.trial_meta(i)
        assert {"start_pose", "final_pose", "yaw", "scale", "reason", "uid"} <= set(meta)
        c2w = np.asarray(ds.read_scan(*s["scan_key"])["meta"]["cambase2world"])
        start, final = acting_clouds("placement", s, meta, c2w)
        # the stored start pose, in cambase, puts the cloud's box centre at p + r_T(O)
        centre_world = np.asarray(meta["start_pose"]["p"])
        assert np.linalg.norm(centre_world - (c2w[:3, :3] @ start.mean(0) + c2w[:3, 3])) < 0.2
        if s["label"]:
            assert np.abs(final - start).max() < 0.1                          # a success barely moves
    amort = measure_amortisation(cfg.identity(), trials=3, seed=0)
    assert amort["trials"] == 3 and amort["labels_agree"] == 1.0      # snapshot = rebuild, label for label
    assert np.isfinite(amort["speedup"]) and amort["rebuilt_s_per_trial"] > 0   # (timings are not asserted)
