"""``o2o datagen``'s flags come from GenerationConfig; ``--config`` files under the command line.

No simulation: these build the GenerationConfig a run would use (its plan identity decides
what every shard holds).
"""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from o2o_core.config_flags import field_values, flag_fields
from sim_datagen.commands import datagen
from sim_datagen.generation.plan import GenerationConfig

REQUIRED = ["--task", "placement", "--split", "train_cat_train_shape", "--trials", "10", "--out", "o"]
#: GenerationConfig fields that are no flag: camera (one flag per entry), env_config (JSON
#: text), the scene-attempt cap, the catalogue (--catalog resolves it).
NOT_FLAGS = {"camera", "env_config", "max_scene_attempts", "catalog"}


def datagen_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="o2o")
    datagen.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["datagen", *argv])


def test_every_generation_field_is_a_flag_with_the_dataclass_default():
    args = datagen_args(["--task", "placement", "--split", "test_cat"])
    for f in flag_fields(GenerationConfig):
        default = None if f.default is dataclasses.MISSING else f.default
        if f.name not in ("task", "split"):
            assert field_values(args, GenerationConfig)[f.name] == default, f.name
    assert {f.name for f in dataclasses.fields(GenerationConfig)} - {
        f.name for f in flag_fields(GenerationConfig)} == NOT_FLAGS
    cfg = datagen.build_config(datagen_args(REQUIRED))
    plain = GenerationConfig(task="placement", split="train_cat_train_shape", trials=10, out="o",
                             camera=cfg.camera)
    assert cfg == plain
    assert cfg.camera == {"backend": "open3d", "distance": 4.0, "width": 448, "height": 448}


def test_datagen_config_file_then_command_line(tmp_path):
    path = tmp_path / "d.yaml"
    path.write_text("seed: 3\npoints: 1024\nobject-points: 256\ntrials-per-scene: 20\ncamera-distance: 3\n"
                    "image-size: 224\ntarget-positives: 5\nworkers: 2\n")
    cfg = datagen.build_config(datagen_args([*REQUIRED, "--config", str(path)]))
    assert (cfg.seed, cfg.n_points, cfg.object_points, cfg.trials_per_scene, cfg.workers) == (3, 1024, 256, 20, 2)
    assert cfg.camera == {"backend": "open3d", "distance": 3.0, "width": 224, "height": 224}
    assert cfg.target_positives == 5
    typed = datagen.build_config(datagen_args([*REQUIRED, "--config", str(path), "--seed", "0", "--points", "512"]))
    assert (typed.seed, typed.n_points, typed.object_points) == (0, 512, 256)
    # the plan identity (what the shards hold) follows the effective values
    assert typed.identity()["seed"] == 0 and typed.identity()["n_points"] == 512


@pytest.mark.parametrize("text, message", [
    ("n_points: 5\n", "unknown key 'n_points'"),
    ("split: test_cat\n", "'split' cannot come from a file"),
    ("backend: ray\n", "unknown key 'backend'"),
    ("points: many\n", "points must be an integer, got 'many'"),
    ("camera-distance: far\n", "camera-distance must be a number"),
])
def test_datagen_config_file_errors(tmp_path, text, message):
    path = tmp_path / "d.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        datagen.build_config(datagen_args([*REQUIRED, "--config", str(path)]))


def test_trials_and_out_may_come_from_the_file_but_stay_required(tmp_path):
    path = tmp_path / "d.yaml"
    path.write_text("trials: 7\nout: somewhere\n")
    cfg = datagen.build_config(datagen_args(["--task", "placement", "--split", "test_cat", "--config", str(path)]))
    assert (cfg.trials, cfg.out) == (7, "somewhere")
    with pytest.raises(ValueError, match="--trials is required"):
        datagen.build_config(datagen_args(["--task", "placement", "--split", "test_cat"]))
