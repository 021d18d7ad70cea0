"""Balanced sampling, augmented negatives, augmentation and input preparation (o2o_core.training)."""

import numpy as np
import pytest

from o2o_core.data.samples import subsample_scene
from o2o_core.training.augment import augment_trial
from o2o_core.training.config import AugmentConfig, TrainConfig
from o2o_core.training.sampler import BalancedBatchSampler
from o2o_core.training.samples import TrainingSamples


def _labels_categories():
    # 200 trials: 'table' has 90 positives, 'cabinet' only 10; negatives 50/50
    labels = np.r_[np.ones(90), np.ones(10), np.zeros(50), np.zeros(50)].astype(int)
    cats = np.array(["table"] * 90 + ["cabinet"] * 10 + ["table"] * 50 + ["cabinet"] * 50)
    return labels, cats


def test_every_batch_is_half_positive_alternating_and_deterministic():
    labels, cats = _labels_categories()
    sampler = BalancedBatchSampler(labels, cats, batch_size=32, steps=20, seed=5)
    for step, batch in enumerate(sampler):
        assert len(batch) == 32
        assert [labels[d.trial] for d in batch] == [1, 0] * 16
        assert not any(d.augmented for d in batch)
        assert batch == sampler.batch(step)
    again = BalancedBatchSampler(labels, cats, batch_size=32, steps=20, seed=5)
    assert again.batch(7) == sampler.batch(7)
    assert sampler.batch(7) != sampler.batch(8)
    assert BalancedBatchSampler(labels, cats, 32, 20, seed=6).batch(7) != sampler.batch(7)


def test_resume_yields_the_same_batches_and_ddp_shares_partition_the_batch():
    labels, cats = _labels_categories()
    full = list(BalancedBatchSampler(labels, cats, 16, 10, seed=1))
    resumed = list(BalancedBatchSampler(labels, cats, 16, 10, seed=1, start_step=6))
    assert resumed == full[6:]
    shares = [list(BalancedBatchSampler(labels, cats, 16, 10, seed=1, rank=r, world_size=2)) for r in range(2)]
    for step in range(10):
        assert shares[0][step] + shares[1][step] == full[step]
        for share in (shares[0][step], shares[1][step]):
            assert sum(labels[d.trial] for d in share) == len(share) // 2


def test_categories_are_balanced_inside_each_label_class():
    labels, cats = _labels_categories()
    sampler = BalancedBatchSampler(labels, cats, batch_size=32, steps=200, seed=0, pool_weights="category-balanced")
    positives = [cats[d.trial] for batch in sampler for d in batch[0::2]]
    share_cabinet = np.mean(np.array(positives) == "cabinet")
    assert 0.45 < share_cabinet < 0.55            # 10 % of the positives, drawn half the time
    plain = BalancedBatchSampler(labels, cats, 32, 200, seed=0)        # natural, the default
    share_plain = np.mean([cats[d.trial] == "cabinet" for batch in plain for d in batch[0::2]])
    assert 0.07 < share_plain < 0.13


def test_augmented_negative_slots_and_bad_input():
    labels, cats = _labels_categories()
    sampler = BalancedBatchSampler(labels, cats, 32, 100, seed=0, augmented_negatives=True)
    negatives = [d for batch in sampler for d in batch[1::2]]
    share = np.mean([d.augmented for d in negatives])
    assert 0.6 < share < 0.73                     # 200 augmented slots vs 100 simulated negatives
    assert all(labels[d.trial] == 0 for d in negatives if not d.augmented)
    with pytest.raises(ValueError, match="no positive"):
        BalancedBatchSampler(np.zeros(5, int), ["a"] * 5, 4, 1)
    with pytest.raises(ValueError, match="even"):
        BalancedBatchSampler(labels, cats, 7, 1)
    with pytest.raises(ValueError, match="shares"):
        BalancedBatchSampler(labels, cats, 6, 1, world_size=2)


def test_task_defaults_follow_the_reference():
    assert TrainConfig(task="placement").augmented_negatives and TrainConfig(task="fitting").augmented_negatives
    assert not TrainConfig(task="pushing").augmented_negatives and not TrainConfig(task="stacking").augmented_negatives
    assert TrainConfig(task="pushing").augment.yaw_range_deg == 0.0       # the push goes along +x
    assert TrainConfig(task="stacking").augment.yaw_range_deg == 180.0
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig(batch_size=31)
    with pytest.raises(ValueError, match="unknown task"):
        TrainConfig(task="juggling")
    assert TrainConfig.from_dict(TrainConfig(task="fitting", steps=7).to_dict()).steps == 7


class _Trials:
    """The reader's sample dict for three trials on one 6-point scan."""

    labels = np.array([1, 0, 1], np.uint8)
    scene_categories = np.array(["table"] * 3)

    def __init__(self, applicable, possible):
        self.applicable, self.possible = np.asarray(applicable, bool), np.asarray(possible, bool)

    def __len__(self):
        return 3

    def __getitem__(self, i):
        xyz = np.arange(18, dtype=np.float32).reshape(6, 3)
        return dict(scene_xyz=xyz, scene_normals=np.tile(np.float32([0, 0, 1]), (6, 1)),
                    applicable=self.applicable, possible=self.possible,
                    object_xyz=np.full((4, 3), 0.1 * i, np.float32), point_index=i, point=xyz[i],
                    label=float(self.labels[i]), scene_category="table", object_category="mug")


def test_augmented_draw_moves_the_query_to_an_applicable_not_possible_point():
    data = _Trials(applicable=[1, 1, 1, 1, 1, 0], possible=[1, 1, 0, 1, 0, 0])
    samples = TrainingSamples(data, np.array([1]), None, None, None)
    for seed in range(20):
        item = samples[(0, True, seed)]
        assert item["label"].item() == 0.0
        query = item["scene_xyz"][item["query_index"][0]].numpy()
        assert tuple(query) in {(6.0, 7.0, 8.0), (12.0, 13.0, 14.0)}   # rows 2 and 4
    plain = samples[(0, False, 0)]
    assert plain["label"].item() == 1.0 and plain["query_index"].item() == 0
    # no candidate point: an original negative (trial 1) stands in, so the batch stays balanced
    fallback = TrainingSamples(_Trials([1] * 6, [1] * 6), np.array([1]), None, None, None)[(0, True, 3)]
    assert fallback["label"].item() == 0.0 and fallback["object_xyz"][0, 0].item() == pytest.approx(0.1)


def test_subsampling_keeps_the_query_point():
    rng = np.random.default_rng(0)
    positions = set()
    for _ in range(50):
        rows, where = subsample_scene(100, 42, 10, rng)
        assert len(rows) == 10 and rows[where] == 42 and len(set(rows.tolist())) == 10
        positions.add(where)
    assert len(positions) > 3                      # not always first
    rows, where = subsample_scene(5, 3, 8, rng)    # more asked than there are: repeats
    assert len(rows) == 8 and rows[where] == 3
    with pytest.raises(ValueError):
        subsample_scene(5, 5, 3, rng)


def test_augmentation_is_a_rigid_yaw_mirror_and_uniform_scale():
    rng = np.random.default_rng(1)
    scene = rng.normal(size=(50, 3)).astype(np.float32)
    normals = rng.normal(size=(50, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    obj = rng.normal(size=(20, 3)).astype(np.float32)
    config = AugmentConfig(yaw_range_deg=180, mirror_y=True, scale_jitter=0.05)
    for seed in range(10):
        s2, n2, o2 = augment_trial(scene, normals, obj, np.random.default_rng(seed), config)
        d_before = np.linalg.norm(scene[:, None] - obj[None], axis=-1)
        d_after = np.linalg.norm(s2[:, None] - o2[None], axis=-1)
        ratio = d_after / d_before
        assert np.allclose(ratio, ratio.flat[0], rtol=1e-4) and 0.95 <= ratio.flat[0] <= 1.05
        assert np.allclose(s2[:, 2], scene[:, 2] * ratio.flat[0], rtol=1e-4, atol=1e-5)   # up stays up
        assert np.allclose(np.linalg.norm(n2, axis=1), 1, atol=1e-5)
        assert np.allclose(n2[:, 2], normals[:, 2], atol=1e-6)
    none = AugmentConfig(yaw_range_deg=0, mirror_y=False, scale_jitter=0)
    s3, n3, o3 = augment_trial(scene, normals, obj, rng, none)
    assert np.allclose(s3, scene) and np.allclose(n3, normals) and np.allclose(o3, obj)


def _rare_and_common():
    """8000 trials on 400 scans of 20: category 'rare' (scans 0-199) has 4 positives in 4000
    trials, 'common' (scans 200-399) 400 in 4000 (two on each of its scans)."""
    scans = np.repeat(np.arange(400), 20)
    labels = np.zeros(8000, int)
    labels[[0, 1000, 2000, 3000]] = 1                             # one positive on each of 4 rare scans
    common = np.flatnonzero(scans >= 200).reshape(200, 20)
    labels[common[:, :2].ravel()] = 1
    cats = np.where(scans < 200, "rare", "common")
    return labels, cats, scans


def _draw_statistics(labels, cats, drawn_positives, drawn_negatives):
    """(max/min draws over the positive trials, mean draws per rare positive / per common
    positive, the rare share of the drawn positives, the training log-odds ratio rare vs common)."""
    counts = np.bincount(drawn_positives, minlength=len(labels))[labels == 1]
    per_trial = {c: counts[cats[labels == 1] == c].mean() for c in ("rare", "common")}
    pos = {c: np.sum(cats[drawn_positives] == c) for c in ("rare", "common")}
    neg = {c: np.sum(cats[drawn_negatives] == c) for c in ("rare", "common")}
    log_odds = np.log(pos["rare"] / neg["rare"]) - np.log(pos["common"] / neg["common"])
    return (counts.max() / max(counts.min(), 1), per_trial["rare"] / per_trial["common"],
            pos["rare"] / len(drawn_positives), log_odds)


#: The data's: the rare share of the positives, and the log-odds ratio rare vs common.
DATA_RARE_SHARE = 4 / 404
DATA_LOG_ODDS = np.log(4 / 3996) - np.log(400 / 3600)


@pytest.mark.parametrize("pool_weights", ["natural", "category-balanced"])
def test_natural_pools_replay_every_positive_equally_and_keep_the_categories_rates(pool_weights):
    """The sampler before drew a category first: each of the 4 rare positives was drawn ~100x
    as often as a common one, and rare scenes looked as successful as common ones."""
    labels, cats, _ = _rare_and_common()
    sampler = BalancedBatchSampler(labels, cats, batch_size=64, steps=1500, seed=0, pool_weights=pool_weights)
    draws = [d.trial for batch in sampler for d in batch]
    spread, rare_vs_common, rare_share, log_odds = _draw_statistics(
        labels, cats, np.array(draws[0::2]), np.array(draws[1::2]))
    if pool_weights == "natural":                 # 48 000 positive draws, ~119 per positive
        assert spread < 2.0 and 0.8 < rare_vs_common < 1.25
        assert rare_share == pytest.approx(DATA_RARE_SHARE, abs=0.002)
        assert log_odds == pytest.approx(DATA_LOG_ODDS, abs=0.25)
    else:                                         # what the bug looks like
        assert spread > 50 and 60 < rare_vs_common < 160
        assert rare_share == pytest.approx(0.5, abs=0.02) and abs(log_odds) < 0.1


@pytest.mark.parametrize("pool_weights", ["natural", "category-balanced"])
def test_grouped_natural_pools_replay_every_positive_equally(pool_weights):
    """The grouped sampler (what the recorded runs used): the same, through its pairs of groups."""
    from o2o_core.training.grouped_sampler import GroupedBatchSampler

    labels, cats, scans = _rare_and_common()
    sampler = GroupedBatchSampler(labels, cats, scans, groups=8, queries=4, steps=1500, seed=0,
                                  pool_weights=pool_weights)
    draws = [(d.trial, labels[d.trial]) for batch in sampler for g in batch for d in g.draws]
    trials, classes = np.array(draws).T
    spread, rare_vs_common, rare_share, log_odds = _draw_statistics(
        labels, cats, trials[classes == 1], trials[classes == 0])
    if pool_weights == "natural":                 # draws come in groups of 4: ~15 groups per positive
        assert spread < 6 and 0.8 < rare_vs_common < 1.25
        assert rare_share == pytest.approx(DATA_RARE_SHARE, abs=0.002)
        assert log_odds == pytest.approx(DATA_LOG_ODDS, abs=0.25)
    else:
        assert spread > 50 and rare_vs_common > 60
        assert rare_share > 0.3                  # 0.5 from the anchors, less from mixed groups


def test_natural_grouped_pairs_do_not_replay_the_lone_positive_of_a_negative_scan():
    """Mixed groups draw the other class from their scan: a scan with 1 positive among 20
    trials in data with 50 % positives has its positive drawn ~10x as often (9.5 at seed 1).  Natural pairs
    stay pure and draw it as often as any other positive."""
    from o2o_core.training.grouped_sampler import GroupedBatchSampler

    scans = np.repeat(np.arange(40), 20)
    labels = np.tile(np.r_[np.ones(10), np.zeros(10)], 40).astype(int)
    labels[scans == 0] = 0
    labels[0] = 1                                                 # scan 0: the lone positive
    cats = np.full(len(labels), "table")
    for pool_weights, low, high in (("natural", 0.6, 1.6), ("category-balanced", 5, 20)):
        sampler = GroupedBatchSampler(labels, cats, scans, groups=8, queries=4, steps=1500, seed=1,
                                      pool_weights=pool_weights)
        drawn = np.array([d.trial for batch in sampler for g in batch for d in g.draws if labels[d.trial]])
        counts = np.bincount(drawn, minlength=len(labels))
        assert low < counts[0] / counts[labels == 1][1:].mean() < high, pool_weights


def test_stored_configs_without_the_recipe_fields_read_as_the_recipe_before():
    stored = TrainConfig(task="fitting").to_dict()
    for key in ("sampler", "lr_schedule", "lr_min", "lr_warmup", "lr_horizon", "ema_decay", "bn_recompute"):
        stored.pop(key)
    old = TrainConfig.from_dict({**stored, "category_balanced": True})
    assert (old.sampler, old.lr_schedule, old.ema_decay, old.bn_recompute, old.weights_kind) == \
        ("category-balanced", "step", 0.0, 0, "last")
    assert TrainConfig.from_dict({**stored, "category_balanced": False}).sampler == "natural"   # uniform was natural
    assert TrainConfig.from_dict(stored).sampler == "category-balanced"
    new = TrainConfig(task="fitting")
    assert (new.sampler, new.lr_schedule, new.ema_decay, new.weights_kind) == ("natural", "cosine", 0.999, "ema")
    assert TrainConfig.from_dict(new.to_dict()) == new
    for bad in (dict(sampler="uniform"), dict(lr_schedule="linear"), dict(ema_decay=1.0), dict(bn_recompute=-1),
                dict(lr_min=2e-3), dict(lr_warmup=10, steps=10), dict(lr_horizon=0)):
        with pytest.raises(ValueError):
            TrainConfig(task="fitting", **bad)
