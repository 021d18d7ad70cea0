"""o2o_core/config_flags.py and ``o2o train``'s flags: defaults from TrainConfig, ``--config`` files.

The precedence is dataclass default < config file < a flag typed on the command line, also
when the typed value equals the default; bad files fail with the file, key and valid keys.
"""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from o2o_core.commands import train
from o2o_core.config_flags import ConfigFlags, field_values, flag_fields, option, resolve
from o2o_core.training.config import METHOD_NAMES, AugmentConfig, TrainConfig

REQUIRED = ["--data", "d", "--out", "o"]


def train_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="o2o")
    train.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["train", *argv])


def write(tmp_path, text: str, name: str = "c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@dataclasses.dataclass
class Toy:
    name: str = option(required=True, help="a name")
    count: int = option(3, help="how many (default %(default)s)")
    rate: float = option(0.5)
    mode: str = option("a", choices=("a", "b"))
    limit: int | None = option(None)
    fancy: bool = option(True, flag="--no-fancy", switch=False, help="plain")
    hidden: int = 7


def toy_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="toy")
    flags = ConfigFlags(parser)
    flags.add_fields(Toy, "name", "count", "rate", "mode", "limit", "fancy")
    flags.add_config_argument("count: 4")
    return parser.parse_args(argv)


def toy(argv: list[str]) -> Toy:
    return Toy(**field_values(resolve(toy_args(argv)), Toy))


def test_flags_take_the_dataclass_defaults_types_and_help():
    assert toy(["--name", "x"]) == Toy(name="x")
    assert [f.name for f in flag_fields(Toy)] == ["name", "count", "rate", "mode", "limit", "fancy"]
    got = toy(["--name", "x", "--count", "5", "--rate", "2", "--limit", "9", "--no-fancy", "--mode", "b"])
    assert got == Toy(name="x", count=5, rate=2.0, mode="b", limit=9, fancy=False)
    assert isinstance(got.rate, float)
    with pytest.raises(SystemExit):
        toy_args([])                                # --name is required
    with pytest.raises(SystemExit):
        toy_args(["--name", "x", "--mode", "c"])    # choices from the dataclass


def test_help_texts_come_from_the_dataclass_with_the_default_filled_in(capsys):
    with pytest.raises(SystemExit):
        toy_args(["--help"])
    out = capsys.readouterr().out
    assert "how many (default 3)" in out and "plain" in out


def test_the_file_overrides_defaults_and_a_typed_flag_overrides_the_file(tmp_path):
    cfg = write(tmp_path, "count: 8\nrate: 1\nno-fancy: true\nlimit: 4\n")
    assert toy(["--name", "x", "--config", cfg]) == Toy(name="x", count=8, rate=1.0, fancy=False, limit=4)
    # typed flags win, also when they repeat the default (3) that the file changes
    assert toy(["--name", "x", "--config", cfg, "--count", "3", "--rate", "0.25"]) == Toy(
        name="x", count=3, rate=0.25, fancy=False, limit=4)
    assert toy(["--count", "3", "--name", "x", "--config", cfg]).count == 3     # order does not matter
    off = write(tmp_path, "no-fancy: false\nlimit: null\n", "off.yaml")
    assert toy(["--name", "x", "--config", off]) == Toy(name="x")
    assert toy(["--name", "x", "--config", write(tmp_path, "", "empty.yaml")]) == Toy(name="x")


@pytest.mark.parametrize("text, message", [
    ("cuont: 2\n", "unknown key 'cuont'; valid keys: count, limit, mode, no-fancy, rate"),
    ("no_fancy: true\n", "unknown key 'no_fancy' (write no-fancy: keys are the flag names, with dashes)"),
    ("hidden: 1\n", "unknown key 'hidden'"),
    ("name: y\n", "'name' cannot come from a file; give --name on the command line"),
    ("count: '2'\n", "count must be an integer, got '2'"),
    ("count: 2.5\n", "count must be an integer, got 2.5"),
    ("count: true\n", "count must be an integer, got True"),
    ("rate: fast\n", "rate must be a number, got 'fast'"),
    ("mode: c\n", "mode must be one of a, b; got 'c'"),
    ("mode: 1\n", "mode must be a string, got 1"),
    ("no-fancy: 1\n", "no-fancy must be true or false (a switch), got 1"),
    ("count: null\n", "count must be an integer, got None"),
    ("- count\n", "expected a mapping of flag names to values, got list"),
    ("count: [1\n", "not valid YAML"),
])
def test_bad_files_are_rejected_naming_the_key(tmp_path, text, message):
    cfg = write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        toy(["--name", "x", "--config", cfg])
    assert message in str(err.value) and cfg in str(err.value)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml does not exist"):
        toy(["--name", "x", "--config", str(tmp_path / "nope.yaml")])


# -- o2o train ---------------------------------------------------------------------------

#: TrainConfig fields that are no flag: the augmentation (its fields are flags), the
#: sha256 of --init (computed), free-form extras.
NOT_FLAGS = {"augment", "init_sha256", "extra"}


def test_every_train_config_field_is_a_flag_with_the_dataclass_default():
    args = train_args(["--task", "placement", *REQUIRED])
    for cls in (TrainConfig, AugmentConfig):
        fields = flag_fields(cls)
        got = field_values(args, cls)
        for f in fields:
            default = f.default if f.name != "yaw_range_deg" else None      # None: the task's default
            assert got[f.name] == default, f.name
    assert {f.name for f in dataclasses.fields(TrainConfig)} - {f.name for f in flag_fields(TrainConfig)} == NOT_FLAGS
    for task in ("placement", "fitting", "pushing", "stacking"):
        assert train.build_config(train_args(["--task", task, *REQUIRED])) == TrainConfig(task=task)


def test_train_choices_are_the_models_methods():
    from o2o_core.models.affordance import METHODS

    assert METHOD_NAMES == METHODS


def test_train_flags_set_the_fields_they_name():
    cfg = train.build_config(train_args([
        "--task", "pushing", *REQUIRED, "--method", "b-bbox", "--workers", "3", "--no-mirror", "--yaw-range", "30",
        "--no-augmented-negatives", "--sampler", "category-balanced", "--batch-size", "16", "--queries", "4",
        "--lr-schedule", "step", "--lr-min", "2e-5", "--lr-warmup", "10", "--lr-horizon", "900",
        "--ema-decay", "0", "--bn-recompute", "8"]))
    assert (cfg.method, cfg.num_workers, cfg.batch_size, cfg.queries) == ("b-bbox", 3, 16, 4)
    assert cfg.augment == AugmentConfig(yaw_range_deg=30.0, mirror_y=False, scale_jitter=0.05)
    assert cfg.augmented_negatives is False and cfg.sampler == "category-balanced"
    assert (cfg.lr_schedule, cfg.lr_min, cfg.lr_warmup, cfg.lr_horizon) == ("step", 2e-5, 10, 900)
    assert (cfg.ema_decay, cfg.bn_recompute, cfg.weights_kind) == (0.0, 8, "last")
    default = train.build_config(train_args(["--task", "pushing", *REQUIRED]))
    assert (default.sampler, default.lr_schedule, default.lr_min, default.ema_decay, default.bn_recompute) == \
        ("natural", "cosine", 1e-5, 0.999, 0)


def test_train_config_file_then_command_line(tmp_path):
    cfg = write(tmp_path, "steps: 2000\nqueries: 4\nlr: 2e-3\nweight-decay: 1e-6\nno-mirror: true\nyaw-range: 90\n"
                          "workers: 2\nthreads: 1\nmethod: ablated\n")
    from_file = train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", cfg]))
    assert from_file == TrainConfig(task="fitting", steps=2000, queries=4, lr=0.002, weight_decay=1e-6, num_workers=2, threads=1,
                                    method="ablated", augment=AugmentConfig(yaw_range_deg=90.0, mirror_y=False))
    both = train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", cfg, "--steps", "1000",
                                          "--yaw-range", "180"]))
    assert (both.steps, both.augment.yaw_range_deg, both.queries) == (1000, 180.0, 4)
    # what the run records (checkpoint.json's train_config) is this effective config
    assert TrainConfig.from_dict(both.to_dict()) == both
    recipe = write(tmp_path, "sampler: category-balanced\nlr-schedule: step\nema-decay: 0\nbn-recompute: 4\n"
                             "lr-min: 1e-6\nlr-warmup: 5\nlr-horizon: 3000\n")
    old = train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", recipe]))
    assert (old.sampler, old.lr_schedule, old.ema_decay, old.bn_recompute) == ("category-balanced", "step", 0.0, 4)
    assert (old.lr_min, old.lr_warmup, old.lr_horizon) == (1e-6, 5, 3000)


def test_train_config_file_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown key 'batch_size' \\(write batch-size"):
        train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", write(tmp_path, "batch_size: 8")]))
    with pytest.raises(ValueError, match="'data' cannot|unknown key 'data'"):
        train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", write(tmp_path, "data: x")]))
    with pytest.raises(ValueError, match="amp must be one of none, bf16; got 'fp16'"):
        train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", write(tmp_path, "amp: fp16")]))
    with pytest.raises(ValueError, match="'task' cannot come from a file"):
        train.build_config(train_args(["--task", "fitting", *REQUIRED, "--config", write(tmp_path, "task: x")]))


def test_a_run_with_a_config_file_records_the_effective_config(tmp_path, capsys):
    """``o2o train --config`` end to end: checkpoint.json's train_config is the merged config."""
    import json

    from o2o_core import cli
    from o2o_core.training.synthetic import write_synthetic_split

    for seed, split in enumerate(("train_cat_train_shape", "train_cat_test_shape")):
        write_synthetic_split(tmp_path / "data", "placement", split, scans=2, trials_per_scan=8, n=128, m=32,
                              seed=seed)
    base = ["train", "--task", "placement", "--data", str(tmp_path / "data"), "--no-progress", "--no-tensorboard"]
    flags = ["--steps", "2", "--batch-size", "4", "--scene-points", "64", "--object-points", "16",
             "--threads", "1", "--val-size", "8", "--log-every", "1", "--queries", "2"]
    assert cli.main([*base, "--out", str(tmp_path / "flags"), *flags]) == 0
    cfg = write(tmp_path, "steps: 3\nbatch-size: 4\nscene-points: 64\nobject-points: 16\nthreads: 1\n"
                          "val-size: 8\nlog-every: 1\nqueries: 2\n")
    assert cli.main([*base, "--out", str(tmp_path / "file"), "--config", cfg, "--steps", "2"]) == 0

    def recorded(run):
        meta = json.loads((tmp_path / run / "checkpoint.json").read_text())
        return meta.get("train_config") or meta["extra"]["train_config"]

    assert recorded("file") == recorded("flags")
    assert recorded("file")["steps"] == 2 and recorded("file")["queries"] == 2
    bad = write(tmp_path, "stepz: 3\n", "bad.yaml")
    assert cli.main([*base, "--out", str(tmp_path / "bad"), "--config", bad]) == 2
    assert "unknown key 'stepz'" in capsys.readouterr().err
