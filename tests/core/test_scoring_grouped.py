"""Grouped scoring (each scan's scene encoded once) gives the reference path's logits, for every method.

Borderline cases built in: scans with more trials than a batch (a scan split into chunks),
chunks of unequal size in one forward (padded queries dropped), a subset of trials in
shuffled order over two shards (results in the order asked for), and a scene subsample
smaller than the scan (each trial its own scene points: scored one trial per sample).
"""

import numpy as np
import pytest
import torch

from o2o_core.data import TrialDataset
from o2o_core.evaluation.scoring import scan_batches, score_trials
from o2o_core.methods import METHODS
from o2o_core.models import build_model
from o2o_core.training.synthetic import write_synthetic_split


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    root = tmp_path_factory.mktemp("grouped")
    path = write_synthetic_split(root, "placement", "test_cat", scans=5, trials_per_scan=7, n=192, m=64,
                                 seed=3, shards=2)
    return TrialDataset(path)


def _subset(ds) -> np.ndarray:
    return np.random.default_rng(0).permutation(len(ds))[:30]        # shuffled, some trials left out


def test_scan_batches_keep_whole_scans_and_every_position_once(split):
    indices = _subset(split)
    batches = scan_batches(split, indices, batch_size=8)
    positions = np.concatenate([c for b in batches for c in b])
    assert sorted(positions.tolist()) == list(range(len(indices)))
    for batch in batches:
        assert sum(len(c) for c in batch) <= 8 or len(batch) == 1
        for chunk in batch:
            keys = {(split.shard_index[indices[j]], split.scan_index[indices[j]]) for j in chunk}
            assert len(keys) == 1 and len(chunk) <= 8
    # a scan with more trials than the batch is cut into chunks
    assert max(len(c) for b in scan_batches(split, np.arange(len(split)), 4) for c in b) == 4


@pytest.mark.parametrize("method", METHODS)
def test_grouped_logits_equal_the_reference_path(split, method, tiny_preset):
    torch.manual_seed(0)
    model = build_model(method, tiny_preset, "placement")
    indices = _subset(split)
    for batch_size in (5, 16):
        ref = score_trials(model, split, indices, batch_size=batch_size, scene_points=192, object_points=48,
                           grouped=False)
        got = score_trials(model, split, indices, batch_size=batch_size, scene_points=192, object_points=48)
        assert np.array_equal(got["trials"], indices) and np.array_equal(got["trials"], ref["trials"])
        assert np.array_equal(got["labels"], ref["labels"])
        np.testing.assert_allclose(got["logits"], ref["logits"], rtol=0, atol=2e-5)
        assert not np.allclose(ref["logits"], ref["logits"][0])      # the comparison is not trivial


def test_a_scene_subsample_smaller_than_the_scan_is_scored_one_trial_per_sample(split, tiny_preset):
    torch.manual_seed(1)
    model = build_model("ours", tiny_preset, "placement")
    indices = _subset(split)
    ref = score_trials(model, split, indices, batch_size=8, scene_points=96, object_points=48, grouped=False)
    got = score_trials(model, split, indices, batch_size=8, scene_points=96, object_points=48)
    np.testing.assert_allclose(got["logits"], ref["logits"], rtol=0, atol=2e-5)
