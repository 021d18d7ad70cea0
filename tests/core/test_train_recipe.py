"""The training recipe: cosine schedule, weight average, BatchNorm recomputation, exact resume.

Runs train tiny networks on a synthetic split (128 scene / 32 object points, batch 8).
"""

import json
import math
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from o2o_core import cli
from o2o_core.training.batchnorm import recompute_batchnorm
from o2o_core.training.config import TrainConfig
from o2o_core.training.convergence import ConvergenceRule, next_target, schedule_horizon
from o2o_core.training.ema import WeightAverage
from o2o_core.training.logger import read_log
from o2o_core.training.schedule import build_scheduler, cosine_lr
from o2o_core.training.synthetic import write_synthetic_split

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _rates(config: TrainConfig, steps: int) -> list[float]:
    """The rate of each update 0 .. steps-1, as the trainer steps its scheduler."""
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=config.lr)
    sched = build_scheduler(opt, config)
    out = []
    for _ in range(steps):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out


def test_cosine_anneals_from_lr_to_lr_min_over_the_budget_with_a_linear_warmup():
    config = TrainConfig(task="placement", steps=100, lr=1e-3, lr_min=1e-5, lr_warmup=10)
    rates = _rates(config, 120)
    assert rates[:10] == pytest.approx([1e-3 * (t + 1) / 10 for t in range(10)])
    assert rates[10] == pytest.approx(1e-3)
    assert rates[55] == pytest.approx(1e-5 + (1e-3 - 1e-5) * 0.5 * (1 + math.cos(math.pi * 0.5)))
    assert all(a >= b for a, b in zip(rates[10:100], rates[11:100]))          # monotone after warm-up
    assert 1e-5 < rates[99] < 1.1e-5 and rates[100:] == pytest.approx([1e-5] * 20)
    assert rates == pytest.approx([cosine_lr(t, 1e-3, 1e-5, 10, 100) for t in range(120)])
    # the horizon, not --steps, when given (a run trained in --resume legs)
    legs = TrainConfig(task="placement", steps=40, lr_horizon=100, lr_warmup=10)
    assert _rates(legs, 40) == pytest.approx(rates[:40])


def test_the_step_schedule_is_the_steplr_of_before():
    config = TrainConfig(task="placement", steps=30, lr_schedule="step", lr_decay=0.5, lr_decay_every=10)
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=config.lr)
    sched = build_scheduler(opt, config)
    assert isinstance(sched, torch.optim.lr_scheduler.StepLR)
    assert _rates(config, 30) == pytest.approx([1e-3] * 10 + [5e-4] * 10 + [2.5e-4] * 10)


def test_weight_average_averages_parameters_and_batchnorm_buffers():
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4))
    ema = WeightAverage(model, decay=0.9)
    expected = {k: v.clone().float() for k, v in model.state_dict().items()}
    for u in range(30):
        with torch.no_grad():
            for p in model.parameters():
                p.add_(torch.randn_like(p))
        model.train()(torch.randn(8, 3))                  # moves running_mean/var, num_batches_tracked
        d = min(0.9, (1 + u) / (10 + u))
        for k, v in model.state_dict().items():
            expected[k] = d * expected[k] + (1 - d) * v if v.is_floating_point() else v.clone()
        ema.update()
    got = ema.module.state_dict()
    for k, v in expected.items():
        torch.testing.assert_close(got[k].float(), v.float(), rtol=1e-5, atol=1e-6, msg=k)
    assert got["1.num_batches_tracked"].item() == 30
    assert not torch.equal(got["0.weight"], model[0].weight)          # an average, not a copy
    copy = WeightAverage(model, decay=0.9)
    copy.load_state_dict(ema.state_dict())
    assert copy.updates == 30 and all(torch.equal(a, b) for a, b in
                                      zip(copy.module.state_dict().values(), got.values()))
    with pytest.raises(ValueError, match="decay"):
        WeightAverage(model, decay=0.5).load_state_dict(ema.state_dict())


def test_batchnorm_recomputation_is_the_plain_average_over_the_batches():
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.BatchNorm1d(4)).eval()
    batches = [{"x": torch.randn(16, 3) * (1 + i) + i} for i in range(5)]
    with torch.no_grad():
        features = [model[0](b["x"]) for b in batches]
    count = recompute_batchnorm(model, batches, lambda m, b, device: m(b["x"]), torch.device("cpu"))
    assert count == 5 and not model.training and model[1].momentum == 0.1          # mode and momentum restored
    mean = torch.stack([f.mean(0) for f in features]).mean(0)                     # each batch counts equally
    var = torch.stack([f.var(0, unbiased=True) for f in features]).mean(0)
    torch.testing.assert_close(model[1].running_mean, mean)
    torch.testing.assert_close(model[1].running_var, var)
    # the default momentum (0.1) would weigh the last batch most: a different answer
    ema_mean = torch.zeros(4)
    for f in features:
        ema_mean = 0.9 * ema_mean + 0.1 * f.mean(0)
    assert not torch.allclose(ema_mean, mean, atol=1e-2)
    assert recompute_batchnorm(model, [], lambda m, b, d: m(b["x"]), torch.device("cpu")) == 0


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("recipe")
    write_synthetic_split(root, "placement", "train_cat_train_shape", scans=4, trials_per_scan=8, n=256, m=48,
                          seed=0, shards=2)
    write_synthetic_split(root, "placement", "train_cat_test_shape", scans=2, trials_per_scan=8, n=256, m=48,
                          seed=1)
    return root


FLAGS = ["--task", "placement", "--batch-size", "8", "--scene-points", "128", "--object-points", "32",
         "--threads", "1", "--val-size", "8", "--no-progress", "--no-tensorboard", "--checkpoint-every", "2",
         "--val-every", "2", "--log-every", "1"]


def _train(data, out, steps, *extra):
    assert cli.main(["train", "--data", str(data), "--out", str(out), "--steps", str(steps), *FLAGS, *extra]) == 0


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("recipe", [
    ("--ema-decay", "0.9", "--bn-recompute", "2", "--queries", "4"),      # the new recipe, grouped batches
    ("--sampler", "category-balanced", "--lr-schedule", "step", "--ema-decay", "0", "--lr-decay-every", "3",
     "--lr-decay", "0.5"),                                              # the recipe before
])
def test_a_resumed_run_repeats_the_uninterrupted_one_bit_for_bit(data, tmp_path, recipe):
    """Rates, saved weights (the average, BatchNorm recomputed), live weights and the average
    itself: a run resumed at step 3 equals the run that went straight to 6."""
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    _train(data, straight, 6, *recipe)
    _train(data, resumed, 3, "--lr-horizon", "6", *recipe)
    _train(data, resumed, 6, "--resume", *recipe)
    assert _same(load_file(str(straight / "checkpoint.safetensors")), load_file(str(resumed / "checkpoint.safetensors")))
    for step in (2, 4, 6):
        name = f"checkpoints/step-{step:07d}.safetensors"
        assert _same(load_file(str(straight / name)), load_file(str(resumed / name))), step
    a, b = (torch.load(run / "train_state.pt", weights_only=True) for run in (straight, resumed))
    assert a.keys() == b.keys()
    rows_a, rows_b = read_log(straight / "log.csv"), read_log(resumed / "log.csv")
    assert [r["lr"] for r in rows_a] == [r["lr"] for r in rows_b] and len(rows_a) == 6
    meta = json.loads((straight / "checkpoint.json").read_text())
    config = TrainConfig.from_dict(meta["extra"]["train_config"])
    if config.ema_decay:
        assert meta["weights"] == "ema" and meta["extra"]["bn_recomputed_batches"] == 2
        assert _same(a["model"], b["model"]) and _same(a["ema"]["model"], b["ema"]["model"])
        assert a["ema"]["updates"] == b["ema"]["updates"] == 6
        saved = load_file(str(straight / "checkpoint.safetensors"))
        assert not _same(saved, a["model"])                           # the checkpoint is not the live weights
        assert [r["lr"] for r in rows_a] == pytest.approx([cosine_lr(t, 1e-3, 1e-5, 0, 6) for t in range(1, 7)])
    else:
        assert meta["weights"] == "last" and "model" not in a and "ema" not in a
        assert [r["lr"] for r in rows_a] == pytest.approx([1e-3, 1e-3, 5e-4, 5e-4, 5e-4, 2.5e-4])


def test_resume_keeps_the_recipe_and_the_cosine_horizon(data, tmp_path, capsys):
    run = tmp_path / "run"
    _train(data, run, 2, "--ema-decay", "0.9")
    for extra, says in ((("--ema-decay", "0.9"), "--lr-horizon 2"),
                        (("--ema-decay", "0.5", "--lr-horizon", "2"), "--ema-decay 0.9"),
                        (("--ema-decay", "0.9", "--lr-horizon", "2", "--sampler", "category-balanced"),
                         "--sampler natural")):
        assert cli.main(["train", "--data", str(data), "--out", str(run), "--steps", "4", "--resume",
                         *FLAGS, *extra]) == 2
        assert says in capsys.readouterr().err
    # past the horizon it trains on at lr_min
    _train(data, run, 4, "--resume", "--ema-decay", "0.9", "--lr-horizon", "2")
    assert [r["lr"] for r in read_log(run / "log.csv")][1:] == pytest.approx([1e-5] * 3)
    # a run of the recipe before (no recipe fields in its checkpoint.json) resumes with the old flags
    meta_path = run / "checkpoint.json"
    meta = json.loads(meta_path.read_text())
    for key in ("sampler", "lr_schedule", "lr_min", "lr_warmup", "lr_horizon", "ema_decay", "bn_recompute"):
        meta["extra"]["train_config"].pop(key)
    meta_path.write_text(json.dumps(meta))
    assert cli.main(["train", "--data", str(data), "--out", str(run), "--steps", "6", "--resume", *FLAGS]) == 2
    assert "sampler='category-balanced'" in capsys.readouterr().err


def test_the_stopping_rule_gives_a_cosine_run_its_budget(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    steps = list(range(250, 5001, 250))
    aps = [0.5 + 0.01 * k for k in range(len(steps))]                 # still rising
    rule = ConvergenceRule(min_steps=1000)
    assert next_target(steps[:8], aps[:8], rule) == 2500                 # the step schedule grows the run
    assert next_target(steps[:8], aps[:8], rule, horizon=5000) == 5000   # a cosine run trains to its budget
    assert next_target(steps, aps, rule, horizon=5000) == "max-steps"    # and stops there, rising or not
    flat = [0.6] * len(steps)
    assert next_target(steps, flat, rule, horizon=5000) == "converged"
    assert schedule_horizon(run / "log.csv") is None                     # no checkpoint.json
    config = TrainConfig(task="placement", steps=2000, lr_horizon=5000)
    (run / "checkpoint.json").write_text(json.dumps({"extra": {"train_config": config.to_dict()}}))
    assert schedule_horizon(run / "log.csv") == 5000
    config.lr_horizon = None
    (run / "checkpoint.json").write_text(json.dumps({"extra": {"train_config": config.to_dict()}}))
    assert schedule_horizon(run / "log.csv") == 2000
    old = {k: v for k, v in config.to_dict().items() if k not in ("lr_schedule", "sampler", "ema_decay")}
    (run / "checkpoint.json").write_text(json.dumps({"extra": {"train_config": old}}))
    assert schedule_horizon(Path(run) / "log.csv") is None               # a run from before: the step schedule


@pytest.mark.parametrize("queries", ["1", "4"])
def test_recomputing_a_finished_runs_batchnorm_is_the_flags_checkpoint(data, tmp_path, queries):
    """recompute_checkpoint_batchnorm on a run trained without --bn-recompute gives, bit for
    bit, the checkpoint of the same run trained with --bn-recompute 2 (training does not
    depend on the flag); without recomputation the statistics differ, so the test can fail."""
    from o2o_core.data import TrialDataset
    from o2o_core.data.splits import TRAIN_SPLIT, split_path
    from o2o_core.training.trainer import recompute_checkpoint_batchnorm

    plain, flagged = tmp_path / "plain", tmp_path / "flagged"
    _train(data, plain, 4, "--ema-decay", "0.9", "--queries", queries)
    _train(data, flagged, 4, "--ema-decay", "0.9", "--queries", queries, "--bn-recompute", "2")
    train_data = TrialDataset(split_path(data, "placement", TRAIN_SPLIT))
    out = recompute_checkpoint_batchnorm(plain / "checkpoint", train_data, 2, tmp_path / "post" / "checkpoint")
    want = load_file(str(flagged / "checkpoint.safetensors"))
    assert _same(load_file(str(out)), want)
    assert not _same(load_file(str(plain / "checkpoint.safetensors")), want)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["extra"]["bn_recomputed_batches"] == 2 and meta["extra"]["train_config"]["bn_recompute"] == 2
    with pytest.raises(ValueError, match="already holds"):
        recompute_checkpoint_batchnorm(out, train_data, 2, tmp_path / "again" / "checkpoint")
    other = TrialDataset(split_path(data, "placement", "train_cat_test_shape"))
    with pytest.raises(ValueError, match="digest"):
        recompute_checkpoint_batchnorm(plain / "checkpoint", other, 2, tmp_path / "wrong" / "checkpoint")
