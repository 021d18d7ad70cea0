"""Where ``--data DIR`` keeps each split (dataset layout ``DIR/<task>/<split>/shard-*.h5``)."""

from __future__ import annotations

from pathlib import Path

from o2o_core.categories import SPLITS
from o2o_core.data.schema import split_dir
from o2o_core.tasks import get_task

TRAIN_SPLIT = "train_cat_train_shape"
EVAL_SPLITS: tuple[str, ...] = ("train_cat_test_shape", "test_cat")


def split_path(data_dir: str | Path, task: str, split: str, required: bool = True) -> Path | None:
    """``DIR/<task>/<split>`` when it holds shards.

    Raises FileNotFoundError (``required``) or returns None when it does not.
    """
    task = get_task(task).name
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    data_dir = Path(data_dir)
    if not data_dir.exists():
        raise FileNotFoundError(f"data directory {data_dir} does not exist")
    path = split_dir(data_dir, task, split)
    if path.is_dir() and any(path.glob("shard-*.h5")):
        return path
    if required:
        raise FileNotFoundError(f"no shards for task {task}, split {split} in {path} "
                                f"(generate them with: o2o datagen --task {task} --split {split} "
                                f"--trials N --out {data_dir})")
    return None
