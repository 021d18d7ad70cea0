"""Helpers of the tests that train and evaluate tiny runs on synthetic splits."""

from o2o_core.training.synthetic import write_synthetic_split

#: The three splits of a task, each written with its index as seed.
SPLITS = ("train_cat_train_shape", "train_cat_test_shape", "test_cat")


def tiny(threads: int = 2) -> list[str]:
    """`o2o train` flags that keep a run small: batch 8, 128 scene and 32 object points."""
    return ["--batch-size", "8", "--scene-points", "128", "--object-points", "32", "--threads", str(threads),
            "--val-size", "16", "--no-progress"]


def write_splits(data, task: str, **kwargs) -> None:
    """The three synthetic splits of ``task`` under ``data`` (seeds 0, 1, 2)."""
    for seed, split in enumerate(SPLITS):
        write_synthetic_split(data, task, split, seed=seed, **kwargs)
