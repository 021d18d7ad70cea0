"""The four SAPIEN task environments (the task-environment interface of base.py): placement, fitting, pushing, stacking.

    from sim_datagen.envs import make_env, TASK_ENVS
    env = make_env("placement", AssetLibrary(), config=None)

Each module holds one task; base.py the shared types (SceneInstance, TrialSpec,
TrialOutcome, Discard) and checks.py / drop.py the shared pose and contact checks.
"""

from __future__ import annotations

from .base import (
    LABEL_CLUTTER,
    LABEL_GROUND,
    LABEL_HEAVY,
    LABEL_ITEM,
    LABEL_PART,
    Discard,
    SceneInstance,
    TaskEnv,
    TrialOutcome,
    TrialSpec,
)
from .fitting import FittingEnv
from .placement import PlacementEnv
from .pushing import PushingEnv
from .stacking import StackingEnv

TASK_ENVS: dict[str, type[TaskEnv]] = {
    "placement": PlacementEnv,
    "fitting": FittingEnv,
    "pushing": PushingEnv,
    "stacking": StackingEnv,
}


def make_env(task: str, assets, config: dict | None = None) -> TaskEnv:
    """The environment of ``task`` over asset library ``assets``; ValueError for unknown names."""
    try:
        cls = TASK_ENVS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASK_ENVS)}") from None
    return cls(assets, config)


__all__ = ["make_env", "TASK_ENVS", "TaskEnv", "SceneInstance", "TrialSpec", "TrialOutcome", "Discard",
           "PlacementEnv", "FittingEnv", "PushingEnv", "StackingEnv", "LABEL_GROUND", "LABEL_HEAVY",
           "LABEL_PART", "LABEL_CLUTTER", "LABEL_ITEM"]
