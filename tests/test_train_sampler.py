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
    sampler = BalancedBatchSampler(labels, cats, batch_size=32, steps=200, seed=0)
    positives = [cats[d.trial] for batch in sampler for d in batch[0::2]]
    share_cabinet = np.mean(np.array(positives) == "cabinet")
    assert 0.45 < share_cabinet < 0.55            # 10 % of the positives, drawn half the time
    plain = BalancedBatchSampler(labels, cats, 32, 200, seed=0, category_balanced=False)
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
