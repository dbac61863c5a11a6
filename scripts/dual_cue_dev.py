"""A development probe, not the agent's rule: two PSL libraries, one on the plain events and one
whose observation events carry the distance driven since the last turn (``heading_cue_dev.py``'s
``CUE=travel``; ``CUE=heading`` for its heading cue), measured as `psl_dev.py` measures (its
arguments pass through).

The distance cue doubled Task 3 but split every view of Task 1's approach and Task 2's laps,
so PSL met combinations no demonstration had. Here the plain library keeps those views whole:
at each stage both libraries predict, and the cued one's action is taken only where it matched
without a fallback and, with ``RULE=deeper`` (the default), from a body at least as long as
the plain one's (``RULE=matched``: whenever it matched; ``RULE=longer``: only from a longer
body). Both libraries' histories then hold the action taken. The probe patches the
benchmark's ``psl`` trainer; run it with ``--workers 1`` (the patch lives in this process), and
``BASELINE=1`` for the same run unpatched:

    python3 scripts/dual_cue_dev.py --sets 4 --rollouts 20 --workers 1
"""

from __future__ import annotations

import os
import runpy
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

os.environ.setdefault("CUE", "travel")  # read by heading_cue_dev at import
sys.path.insert(0, str(Path(__file__).parent))

import heading_cue_dev  # noqa: E402

from psl_gym.agents.encoding import EPISODE_START, EventEncoder  # noqa: E402
from psl_gym.agents.psl_agent import (  # noqa: E402
    EnvMemory,
    PSLAgent,
    batched_predict,
)
from psl_gym.experiments import benchmark  # noqa: E402
from psl_gym.experiments.training import fit_psl  # noqa: E402

RULE = os.environ.get("RULE", "deeper")
RULES = ("deeper", "matched", "longer")


@dataclass(frozen=True)
class CueEncoder(EventEncoder):
    """The encoder whose episodes carry the distance cue as a ninth observation element."""

    def episode_events(self, observations, actions, max_speed):  # noqa: ANN001, ANN201
        return heading_cue_dev.episode_events(self, observations, actions, max_speed)


@dataclass(frozen=True)
class DualMemory:
    """Both libraries' memories (each history holds the actions taken) and the cue's state."""

    plain: EnvMemory = EnvMemory()
    cued: EnvMemory = EnvMemory()
    cue: Any = None  # a HeadingCue, made at the episode's first stage


class DualAgent:
    """The plain and the cued PSL agent; the cued one's action where ``RULE`` says."""

    def __init__(self, plain: PSLAgent, cued: PSLAgent) -> None:
        self.plain, self.cued = plain, cued
        self.max_speed, self.env_ids = plain.max_speed, plain.env_ids
        self.observation_space, self.action_space = plain.observation_space, plain.action_space
        self.cued_stages = self.stages = 0

    @property
    def no_match_count(self) -> int:
        return self.plain.no_match_count

    def statistics(self) -> dict[str, Any]:
        return self.plain.statistics()

    def act(self, memory: DualMemory, observation: Any) -> tuple[tuple[int, int], DualMemory]:
        cue = memory.cue or heading_cue_dev.HeadingCue()
        levels = self.plain.encoder.observation_event(observation, memory.plain.levels)
        cued_levels = (*levels, cue.reading)
        plain_action, plain = self.plain.act(memory.plain, observation, levels)
        cued_action, cued = self.cued.act(memory.cued, observation, cued_levels)
        cued_matched = cued.no_match == memory.cued.no_match
        plain_matched = plain.no_match == memory.plain.no_match
        take_cued = cued_matched
        if cued_matched and plain_matched and RULE != "matched":
            # matched without a fallback: each predicted from its history with the view seen
            cued_depth = _depth(self.cued, memory.cued, cued_levels)
            plain_depth = _depth(self.plain, memory.plain, levels)
            take_cued = cued_depth > plain_depth if RULE == "longer" else cued_depth >= plain_depth
        action = cued_action if take_cued else plain_action
        self.stages += 1
        self.cued_stages += take_cued
        plain = replace(plain, history=(*plain.history[:-1], action), last_action=action)
        cued = replace(cued, history=(*cued.history[:-1], action), last_action=action)
        cue.advance(action)
        return action, DualMemory(plain, cued, cue)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):  # noqa: ANN001, ANN201
        return batched_predict(
            self.act, DualMemory, self.max_speed, observation, state, episode_start
        )


def _depth(agent: PSLAgent, memory: EnvMemory, levels: tuple[int, ...]) -> int:
    """How long a body ``agent``'s library predicted from, ``levels`` seen after ``memory``."""
    history = (*(memory.history or (EPISODE_START,)), levels)[-agent._history_cap :]
    return agent.library.match(history)[1]


def train(demos: Any, encoder: dict[str, float] | None = None, **options: Any) -> DualAgent:
    """The benchmark's ``psl`` trainer for the probe: both libraries, ``encoder``'s fields each."""
    fields = encoder or {}
    plain = fit_psl(demos, encoder=EventEncoder(**fields), **options)
    return DualAgent(plain, fit_psl(demos, encoder=CueEncoder(**fields), **options))


if __name__ == "__main__":
    if RULE not in RULES:
        raise SystemExit(f"RULE must be one of {RULES}, got {RULE!r}")
    if not os.environ.get("BASELINE"):
        benchmark.TRAINED_AGENTS["psl"] = train
    sys.argv = ["psl_dev.py", *sys.argv[1:]]
    runpy.run_path(str(Path(__file__).with_name("psl_dev.py")), run_name="__main__")
