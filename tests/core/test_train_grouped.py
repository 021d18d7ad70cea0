"""Grouped training batches: G scenes x Q queries, each scene and acting object encoded once.

Covers the grouped sampler's guarantees (class and category balance, augmented negatives,
determinism and resume, DDP shares), the group's shared subsample, and that the grouped
forward pass gives the per-sample logits in eval mode for every method.
"""

import numpy as np
import pytest
import torch

from o2o_core.evaluation.scoring import grouped_logits
from o2o_core.models import METHODS, build_model
from o2o_core.training.config import AugmentConfig
from o2o_core.training.grouped_sampler import GroupedBatchSampler, scan_ids_of
from o2o_core.training.grouped_samples import (
    GroupedSamples,
    collate_groups,
    flatten_groups,
    subsample_scene_queries,
)

#: Few-point ``tiny_preset`` models (tests/conftest.py) on one torch thread.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _trials():
    """240 trials on 24 scans of 10 trials.  Scans 0-17 'table' (mixed labels), 18-21
    'cabinet' (mixed), 22 'cabinet' positives only, 23 'cabinet' negatives only."""
    scans = np.repeat(np.arange(24), 10)
    labels = np.tile([1, 0, 0, 1, 0, 1, 0, 0, 0, 1], 24)
    labels[scans == 22], labels[scans == 23] = 1, 0
    cats = np.where(scans < 18, "table", "cabinet")
    return labels, cats, scans


def _label(labels, draw):
    return 0 if draw.augmented else labels[draw.trial]


def test_grouped_batches_are_balanced_one_scan_per_group_and_deterministic():
    labels, cats, scans = _trials()
    sampler = GroupedBatchSampler(labels, cats, scans, groups=4, queries=6, steps=30, seed=3,
                                  pool_weights="category-balanced")
    mixed = pure = 0
    for step, batch in enumerate(sampler):
        assert len(batch) == 4 and all(len(g.draws) == 6 for g in batch)
        assert sum(_label(labels, d) for g in batch for d in g.draws) == 12          # half positives
        for g in batch:
            assert {scans[d.trial] for d in g.draws} == {g.scan}                     # one scan per group
        for pair in (batch[0:2], batch[2:4]):
            counts = [sum(_label(labels, d) for d in g.draws) for g in pair]
            mixed += counts == [3, 3]
            pure += counts == [6, 0]
            assert counts in ([3, 3], [6, 0])
        assert batch == sampler.batch(step)
    assert mixed and pure                 # scans 22/23 force pure pairs now and then
    old = dict(pool_weights="category-balanced")
    again = GroupedBatchSampler(labels, cats, scans, 4, 6, 30, seed=3, **old)
    assert again.batch(11) == sampler.batch(11) and sampler.batch(11) != sampler.batch(12)
    assert GroupedBatchSampler(labels, cats, scans, 4, 6, 30, seed=4, **old).batch(11) != sampler.batch(11)
    resumed = list(GroupedBatchSampler(labels, cats, scans, 4, 6, 30, seed=3, start_step=20, **old))
    assert resumed == list(sampler)[20:]
    shares = [list(GroupedBatchSampler(labels, cats, scans, 4, 6, 30, seed=3, rank=r, world_size=2, **old))
              for r in range(2)]
    for step in range(30):
        assert shares[0][step] + shares[1][step] == sampler.batch(step)
        assert all(sum(_label(labels, d) for g in share[step] for d in g.draws) == 6 for share in shares)
    natural = GroupedBatchSampler(labels, cats, scans, groups=4, queries=6, steps=30, seed=3)
    for batch in natural:                 # natural pairs are pure: Q positives, then Q negatives
        assert [sum(_label(labels, d) for d in g.draws) for g in batch] == [6, 0, 6, 0]
        assert all({scans[d.trial] for d in g.draws} == {g.scan} for g in batch)


def test_categories_are_uniform_and_one_query_groups_match_the_one_query_sampler():
    labels, cats, scans = _trials()
    sampler = GroupedBatchSampler(labels, cats, scans, groups=8, queries=4, steps=150, seed=0,
                                  pool_weights="category-balanced")
    positives = [cats[d.trial] for b in sampler for g in b for d in g.draws if _label(labels, d)]
    assert 0.45 < np.mean(np.array(positives) == "cabinet") < 0.55     # 5 of 24 scans, drawn half the time
    plain = GroupedBatchSampler(labels, cats, scans, 8, 4, 150, seed=0)          # natural, the default
    share = np.mean([cats[d.trial] == "cabinet" for b in plain for g in b for d in g.draws if _label(labels, d)])
    assert 0.14 < share < 0.28                                          # 5/24 of the positives
    single = GroupedBatchSampler(labels, cats, scans, groups=32, queries=1, steps=20, seed=0)
    for batch in single:
        assert [labels[g.draws[0].trial] for g in batch] == [1, 0] * 16


def test_augmented_negatives_borrow_a_positive_object_in_mixed_groups():
    labels, cats, scans = _trials()
    sampler = GroupedBatchSampler(labels, cats, scans, 4, 6, 60, seed=1, augmented_negatives=True,
                                  pool_weights="category-balanced")           # mixed groups
    negatives = [(g, i, d) for b in sampler for g in b for i, d in enumerate(g.draws) if not _label(labels, d)
                 or d.augmented]
    assert 0.5 < np.mean([d.augmented for _, _, d in negatives]) < 0.8
    for g, i, d in negatives:
        if d.augmented and sum(labels[x.trial] for x in g.draws if not x.augmented) == 3:    # a mixed group
            assert d.trial == g.draws[i - 1].trial and labels[d.trial] == 1
    with pytest.raises(ValueError, match="even"):
        GroupedBatchSampler(labels, cats, scans, 3, 4, 1)
    with pytest.raises(ValueError, match="pairs"):
        GroupedBatchSampler(labels, cats, scans, 2, 4, 1, world_size=2)
    with pytest.raises(ValueError, match="length"):
        GroupedBatchSampler(labels, cats, scans[:-1], 2, 4, 1)
    with pytest.raises(ValueError, match="shard_index"):
        scan_ids_of(object())


def test_natural_negative_groups_share_one_object_among_their_augmented_draws():
    """Natural pairs are pure, so an augmented negative has no positive to borrow from: it
    borrows the group's first simulated negative's object (or the first draw's), on the same
    scan; without that a natural batch encoded ~35 % more objects (26 vs 19 per batch)."""
    labels, cats, scans = _trials()
    sampler = GroupedBatchSampler(labels, cats, scans, 4, 6, 60, seed=1, augmented_negatives=True)
    shared = 0
    for batch in sampler:
        for g in batch[1::2]:                                     # the negative-anchored, pure groups
            simulated = [d.trial for d in g.draws if not d.augmented]
            lenders = {d.trial for d in g.draws if d.augmented}
            assert all(not labels[t] for t in simulated)
            assert lenders <= {simulated[0] if simulated else g.draws[0].trial}
            assert all(scans[d.trial] == g.scan for d in g.draws)
            shared += len(lenders) == 1 and sum(d.augmented for d in g.draws) > 1
    assert shared > 50


def test_group_subsample_keeps_every_query_point():
    rng = np.random.default_rng(0)
    for _ in range(50):
        queries = rng.integers(0, 300, size=7)
        queries[3] = queries[1]                                   # a repeated query point
        rows, positions = subsample_scene_queries(300, queries, 40, rng)
        assert len(rows) == 40 and np.array_equal(rows[positions], queries)
        assert len(set(rows.tolist())) == 40                      # no repeats while the scan has points
    rows, positions = subsample_scene_queries(5, [4, 1], 9, rng)  # more than the scan: repeats
    assert len(rows) == 9 and np.array_equal(rows[positions], [4, 1])
    with pytest.raises(ValueError, match="distinct query points"):
        subsample_scene_queries(100, np.arange(10), 8, rng)
    with pytest.raises(ValueError, match="outside"):
        subsample_scene_queries(100, [100], 8, rng)


@pytest.fixture(scope="module")
def grouped_data(tmp_path_factory):
    from o2o_core.data import TrialDataset
    from o2o_core.training.synthetic import write_synthetic_split

    root = tmp_path_factory.mktemp("grouped")
    write_synthetic_split(root, "placement", "train", scans=4, trials_per_scan=10, n=400, m=60, seed=2,
                          shards=2)
    return TrialDataset(root / "placement" / "train")


def _batch(preset, data, groups=2, queries=4, step=0, augment=None):
    scan_ids = scan_ids_of(data)
    sampler = GroupedBatchSampler(data.labels, data.scene_categories, scan_ids, groups, queries, 10, seed=0,
                                  augmented_negatives=True)
    samples = GroupedSamples(data, scan_ids, preset.n_scene, preset.n_object, augment)
    return collate_groups([samples[g] for g in sampler.batch(step)]), sampler.batch(step)


def test_grouped_samples_share_the_scan_subsample_and_the_objects(grouped_data, tiny_preset):
    batch, groups = _batch(tiny_preset, grouped_data, augment=AugmentConfig(yaw_range_deg=180))
    assert batch["scene_xyz"].shape == (2, tiny_preset.n_scene, 3) and batch["query_index"].shape == (2, 4)
    assert batch["object_xyz"].shape[1:] == (tiny_preset.n_object, 3)
    assert int(batch["object_index"].max()) == len(batch["object_xyz"]) - 1
    for g, group in enumerate(groups):
        trials = [d.trial for d in group.draws]
        same = [trials.index(t) for t in trials]                  # a repeated trial shares its object row
        assert batch["object_index"][g].tolist() == [batch["object_index"][g, j].item() for j in same]
        for j, d in enumerate(group.draws):                       # the query point is the trial's (unaugmented)
            if not d.augmented:
                sample = grouped_data[d.trial]
                assert batch["label"][g, j].item() == sample["label"]
    plain, _ = _batch(tiny_preset, grouped_data, augment=None)
    for g, group in enumerate(groups):
        for j, d in enumerate(group.draws):
            point = plain["scene_xyz"][g, plain["query_index"][g, j]].numpy()
            sample = grouped_data[d.trial]
            if not d.augmented:
                assert np.array_equal(point, sample["scene_xyz"][sample["point_index"]])
            else:
                row = int(np.flatnonzero((sample["scene_xyz"] == point).all(1))[0])
                assert sample["applicable"][row] and not sample["possible"][row]
    flat = flatten_groups(plain)
    assert flat["scene_xyz"].shape == (8, tiny_preset.n_scene, 3) and flat["query_index"].shape == (8, 1)
    assert torch.equal(flat["scene_xyz"][5], plain["scene_xyz"][1])


@pytest.mark.parametrize("method", METHODS)
def test_grouped_forward_equals_per_sample_in_eval_mode(grouped_data, method, tiny_preset):
    torch.manual_seed(0)
    batch, _ = _batch(tiny_preset, grouped_data, groups=2, queries=6, step=3)
    model = build_model(method, tiny_preset)
    for mod in model.modules():                    # non-trivial BatchNorm statistics
        if isinstance(mod, torch.nn.BatchNorm1d):
            mod.running_mean.uniform_(-0.2, 0.2)
            mod.running_var.uniform_(0.5, 2.0)
    model.eval()
    flat = flatten_groups(batch)
    with torch.no_grad():
        spread = model(flat["scene_xyz"], flat["scene_normals"], flat["object_xyz"], flat["query_index"]).std()
        model.critic.mlp.lin1.weight /= spread     # logits spread ~1 (a fresh critic is nearly constant)
        grouped = grouped_logits(model, batch, torch.device("cpu"))
        single = model(flat["scene_xyz"], flat["scene_normals"], flat["object_xyz"], flat["query_index"]).reshape(-1)
    assert grouped.shape == (12,)
    assert grouped.std() > 0.3                     # the logits differ between queries: a real comparison
    assert torch.allclose(grouped, single, atol=1e-4, rtol=0), (grouped - single).abs().max()
    # a wrong object assignment is caught: the test can fail
    wrong = dict(batch, object_index=batch["object_index"].roll(1, dims=1))
    with torch.no_grad():
        moved = grouped_logits(model, wrong, torch.device("cpu"))
    assert not torch.allclose(moved, single, atol=1e-4, rtol=0)


def test_grouped_forward_trains_and_rejects_bad_object_index(grouped_data, tiny_preset):
    batch, _ = _batch(tiny_preset, grouped_data)
    model = build_model("ours", tiny_preset)
    logits = grouped_logits(model, batch, torch.device("cpu"))
    torch.nn.functional.binary_cross_entropy_with_logits(logits, batch["label"].reshape(-1)).backward()
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)
    with pytest.raises(ValueError, match="object_index values"):
        model(batch["scene_xyz"], batch["scene_normals"], batch["object_xyz"], batch["query_index"],
              batch["object_index"] + 100)
    with pytest.raises(ValueError, match="shape of query_idx"):
        model(batch["scene_xyz"], batch["scene_normals"], batch["object_xyz"], batch["query_index"],
              batch["object_index"][:, :2])


def test_bf16_autocast_only_where_the_cpu_has_native_bf16():
    from o2o_core.platform.cpu_features import CpuFeatures
    from o2o_core.training.trainer import effective_amp

    zen3 = CpuFeatures("AMD EPYC 7B13", "x86_64", frozenset({"avx2", "fma"}), "AVX2")
    sapphire = CpuFeatures("Intel Xeon", "x86_64", frozenset({"avx2", "avx512f", "amx_bf16", "amx_tile"}), "AVX512")
    amp, warning = effective_amp("bf16", torch.device("cpu"), zen3)
    assert amp == "none" and "no native bf16" in warning and "AMD EPYC 7B13" in warning
    assert effective_amp("bf16", torch.device("cpu"), sapphire) == ("bf16", None)
    assert effective_amp("none", torch.device("cpu"), zen3) == ("none", None)
    assert effective_amp("bf16", torch.device("cuda"), zen3) == ("bf16", None)


def test_grouped_config_checks():
    from o2o_core.training.config import TrainConfig

    assert TrainConfig(batch_size=32, queries=8).queries == 8
    with pytest.raises(ValueError, match="even number of groups"):
        TrainConfig(batch_size=24, queries=8)          # 3 groups
    with pytest.raises(ValueError, match="even number of groups"):
        TrainConfig(batch_size=32, queries=5)
    with pytest.raises(ValueError, match="queries must be"):
        TrainConfig(queries=0)


def test_grouped_training_resumes_bit_identically(tmp_path):
    from safetensors.torch import load_file

    from o2o_core import cli
    from o2o_core.training.synthetic import write_synthetic_split

    write_synthetic_split(tmp_path / "data", "placement", "train_cat_train_shape", scans=4, trials_per_scan=8,
                          n=256, m=48, seed=0, shards=2)
    flags = ["--task", "placement", "--data", str(tmp_path / "data"), "--batch-size", "8", "--queries", "4",
             "--scene-points", "128", "--object-points", "32", "--threads", "1", "--val-size", "0",
             "--no-progress", "--no-tensorboard", "--checkpoint-every", "2", "--log-every", "1"]
    assert cli.main(["train", "--out", str(tmp_path / "straight"), "--steps", "4", *flags]) == 0
    assert cli.main(["train", "--out", str(tmp_path / "resumed"), "--steps", "2", "--lr-horizon", "4", *flags]) == 0
    resume_other_q = [f if f != "4" else "2" for f in flags]
    assert cli.main(["train", "--out", str(tmp_path / "resumed"), "--steps", "4", "--resume", *resume_other_q]) == 2
    assert cli.main(["train", "--out", str(tmp_path / "resumed"), "--steps", "4", "--resume", *flags]) == 0
    a = load_file(str(tmp_path / "straight" / "checkpoint.safetensors"))
    b = load_file(str(tmp_path / "resumed" / "checkpoint.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    two = load_file(str(tmp_path / "resumed" / "checkpoints" / "step-0000002.safetensors"))
    assert not all(torch.equal(a[k], two[k]) for k in a)        # the last two steps did change the weights


class _OneScan:
    """Four trials on one 6-point scan; trial 1 is the only simulated negative."""

    labels = np.array([1, 0, 1, 1], np.uint8)

    def __init__(self, possible):
        self.possible = np.asarray(possible, bool)

    def __len__(self):
        return 4

    def __getitem__(self, i):
        xyz = np.arange(18, dtype=np.float32).reshape(6, 3)
        return dict(scene_xyz=xyz, scene_normals=np.tile(np.float32([0, 0, 1]), (6, 1)),
                    applicable=np.ones(6, bool), possible=self.possible,
                    object_xyz=np.full((4, 3), 0.1 * i, np.float32), point_index=i,
                    label=float(self.labels[i]), scan_key=(0, 0))


def test_augmented_draw_without_a_candidate_point_falls_back_to_a_negative_of_the_same_scan():
    from o2o_core.training.grouped_sampler import Group
    from o2o_core.training.sampler import Draw

    group = Group(0, (Draw(0, False, 1), Draw(0, True, 2), Draw(2, False, 3), Draw(3, True, 4)), 5)
    moved = GroupedSamples(_OneScan([1, 1, 0, 1, 1, 1]), np.zeros(4, int), None, None, None)[group]
    assert moved["label"].tolist() == [1, 0, 1, 0]
    assert moved["query_index"][1].item() == 2 and moved["query_index"][3].item() == 2   # the one candidate
    assert moved["object_index"].tolist() == [0, 0, 1, 2]          # the augmented draws keep their objects
    fallback = GroupedSamples(_OneScan([1] * 6), np.zeros(4, int), None, None, None)[group]
    assert fallback["label"].tolist() == [1, 0, 1, 0]
    assert fallback["query_index"][1].item() == 1                   # trial 1's own point ...
    assert fallback["object_xyz"][fallback["object_index"][1], 0, 0].item() == pytest.approx(0.1)  # ... and object
