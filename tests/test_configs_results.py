"""configs/results/*.yaml say what experiments/pipeline.sh passes as flags.

The test reads the pipeline's ``o2o train`` command (function ``train_to``) and its
``o2o datagen`` command (function ``datagen`` and the calls of each ``stage_data_*``),
expands the script's variables with the script's own defaults, and checks that the same
per-run flags plus ``--config configs/results/<file>.yaml`` give the same effective config
(TrainConfig / GenerationConfig).  The recipe flags (those a config file may hold) must all
come from the file; the per-run ones (named in :data:`PER_RUN`, values from the script)
stay on the command line, as configs/README.md says.
"""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest
import yaml

from o2o_core.commands import train
from sim_datagen.commands import datagen

REPO = Path(__file__).resolve().parents[1]
SCRIPT = (REPO / "experiments" / "pipeline.sh").read_text()
CONFIGS = REPO / "configs" / "results"
#: Flags given per run, not by a recipe file (values: read from the script).
PER_RUN = {"train": {"task", "method", "data", "out", "steps", "threads"},
           "datagen": {"task", "split", "out", "trials", "target-positives", "max-trials"}}


def function_body(name: str) -> str:
    match = re.search(rf"^{name}\(\) {{(.*?)^}}", SCRIPT, re.S | re.M)
    assert match, f"no function {name}() in experiments/pipeline.sh"
    return match.group(1)


def globals_() -> dict[str, str]:
    """NAME=${NAME:-default} and NAME="value" assignments at the script's top level."""
    found = {k: v.strip('"') for k, v in re.findall(r'^(\w+)=\$\{\w+:-([^}]*)\}', SCRIPT, re.M)}
    found |= dict(re.findall(r'^(\w+)="([^"$]*)"', SCRIPT, re.M))
    return found


def command(body: str, start: str) -> str:
    """The (backslash-joined) line of ``body`` that runs ``start``, up to a redirection."""
    text = body.replace("\\\n", " ")
    line = next(line for line in text.splitlines() if start in line)
    return line[line.index(start):].split(">>")[0]


def expand(line: str, variables: dict[str, str], at: list[str] | None = None) -> list[str]:
    """Words of ``line`` with $NAME / ${NAME} / "$@" substituted (results word-split)."""
    words = []
    for token in shlex.split(line):
        if token == "$@":
            words += at or []
            continue
        value = re.sub(r"\$\{?(\w+)\}?", lambda m: variables[m.group(1)], token)
        words += value.split()
    return words


def groups(words: list[str]) -> list[list[str]]:
    """[flag, value...] groups of an argument list."""
    out: list[list[str]] = []
    for word in words:
        if word.startswith("--"):
            out.append([word])
        else:
            out[-1].append(word)
    return out


def parse(register, command_name: str, argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="o2o")
    register(parser.add_subparsers(dest="command"))
    return parser.parse_args([command_name, *argv])


def compare(register, build, command_name: str, words: list[str], config: Path):
    """(config from the pipeline's words, config from its per-run words + --config FILE)."""
    args = parse(register, command_name, words)
    recipe_keys = set(args._config_flags.flags) - PER_RUN[command_name]
    per_run = [w for g in groups(words) if g[0][2:] not in recipe_keys for w in g]
    recipe = {g[0][2:] for g in groups(words) if g[0][2:] in recipe_keys}
    assert set(yaml.safe_load(config.read_text())) == recipe, (
        f"{config.name} holds other keys than the recipe flags of the pipeline")
    return build(args), build(parse(register, command_name, [*per_run, "--config", str(config)]))


def train_words(task: str, method: str) -> list[str]:
    line = command(function_body("train_to"), "$O2O train")
    variables = globals_() | {"O2O": "o2o", "1": task, "2": method, "3": "1000", "4": "1",
                              "out": f"runs/{task}-{method}", "resume": ""}
    return expand(line, variables)[2:]


def test_train_recipe_file_gives_the_pipelines_config():
    methods = ["ours", *globals_()["METHODS_OTHER"].split()]
    assert len(methods) == 5
    for task in globals_()["ALL_TASKS"].split():
        for method in methods:
            from_flags, from_file = compare(train.register, train.build_config, "train",
                                            train_words(task, method), CONFIGS / "train.yaml")
            assert from_flags == from_file, (task, method)


def without_substitutions(line: str, replacement: str) -> str:
    """``line`` with every (nested) ``$( ... )`` replaced by ``replacement``."""
    out, depth, i = [], 0, 0
    while i < len(line):
        if line.startswith("$(", i):
            if depth == 0:
                out.append(replacement)
            depth, i = depth + 1, i + 2
            continue
        if depth and line[i] == "(":
            depth += 1
        elif depth and line[i] == ")":
            depth -= 1
        elif not depth:
            out.append(line[i])
        i += 1
    return "".join(out)


def datagen_calls(stage: str) -> list[list[str]]:
    """The argument lists of ``datagen`` in function stage_data_<stage> (loops unrolled)."""
    body = function_body(f"stage_data_{stage}")
    loop = re.search(r"for (\w+) in ([^;]+); do", body)
    values = [{}] if loop is None else [{loop.group(1): v} for v in loop.group(2).split()]
    calls = []
    for line in body.replace("\\\n", " ").splitlines():
        line = line.strip()
        if not line.startswith("datagen "):
            continue
        line = without_substitutions(line, "--trials 100")       # the per-run budget (trials_for)
        for extra in values:
            calls.append(expand(line, globals_() | {"1": "placement"} | extra)[1:])
    assert calls, f"stage_data_{stage} calls no datagen"
    return calls


def datagen_words(call: list[str]) -> list[str]:
    line = command(function_body("datagen"), "$O2O datagen")
    local = re.search(r"local (.*)", function_body("datagen")).group(1)
    names = re.findall(r'(\w+)="\$(\d)"', local)
    variables = globals_() | {"O2O": "o2o"} | {name: call[int(i) - 1] for name, i in names}
    return expand(line, variables, at=call[len(names):])[2:]


@pytest.mark.parametrize("stage", ["val", "eval", "train"])
def test_datagen_recipe_files_give_the_pipelines_config(stage):
    config = CONFIGS / f"datagen-{stage}.yaml"
    for call in datagen_calls(stage):
        from_flags, from_file = compare(datagen.register, datagen.build_config, "datagen",
                                        datagen_words(call), config)
        assert from_flags == from_file, call
        assert from_file.identity() == from_flags.identity()


def test_the_expansion_reads_the_script():
    """The parsing above sees the values the script passes (a broken parser fails here)."""
    words = train_words("placement", "ours")
    assert words[:4] == ["--task", "placement", "--method", "ours"]
    assert "--val-every" in words and "--no-tensorboard" in words
    val = datagen_words(datagen_calls("val")[0])
    assert val[val.index("--split") + 1] == "train_cat_test_shape"
    assert val[val.index("--points") + 1] == globals_()["POINTS"].split()[1]
    assert {tuple(c[:2]) for c in datagen_calls("eval")} == {("placement", "train_cat_test_shape"),
                                                           ("placement", "test_cat")}


def test_every_configs_file_loads(tmp_path):
    """Every configs/**/*.yaml is accepted by the command its name starts with."""
    files = sorted((REPO / "configs").rglob("*.yaml"))
    assert len(files) >= 4
    for path in files:
        if path.name.startswith("train"):
            train.build_config(parse(train.register, "train", ["--task", "fitting", "--data", "d", "--out", "o",
                                                               "--config", str(path)]))
        elif path.name.startswith("datagen"):
            datagen.build_config(parse(datagen.register, "datagen", [
                "--task", "fitting", "--split", "test_cat", "--trials", "5", "--out", "o", "--config", str(path)]))
        else:
            pytest.fail(f"{path}: name it train*.yaml or datagen*.yaml")
