"""Agents that drive the Khepera: the PSL agent, its event encoder, teachers and baselines."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from psl_gym.agents.encoding import EventEncoder
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.fileio import FileFormatError

__all__ = ["EventEncoder", "PSLAgent", "load_agent"]


def load_agent(path: str | os.PathLike) -> Any:
    """Load a policy file: a PSL agent, else a baseline via ``psl_gym.agents.baselines``.

    Raises ``FileFormatError`` naming the file when it is neither.
    """
    try:
        return PSLAgent.load(path)
    except FileFormatError as psl_error:
        if not Path(path).is_file():
            raise
        try:
            from psl_gym.agents.baselines import load_baseline
        except ImportError:
            raise psl_error from None
        try:
            return load_baseline(path)
        except Exception as exc:  # any failure of the other loader: report both readings
            raise FileFormatError(
                path, f"neither a PSL agent ({psl_error.problem}) nor a baseline ({exc})"
            ) from None
