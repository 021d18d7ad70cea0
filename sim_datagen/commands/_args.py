"""Argument parsing shared by the data-generation commands (not a command itself)."""

from __future__ import annotations

import json


def parse_env_config(text: str) -> dict:
    """The ``--env-config`` value (a JSON object of task-environment options) as a dict.

    Raises ValueError naming the problem when ``text`` is not JSON or not a JSON object.
    """
    try:
        env_config = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--env-config is not valid JSON: {exc}") from None
    if not isinstance(env_config, dict):
        raise ValueError("--env-config must be a JSON object")
    return env_config
