"""PSL under a wall reflex: a hand-written lowest layer that steers away from a side wall in
reach (a development probe; nothing in psl-gym uses it).

A learner of your own for the benchmark (``MODULE:FUNCTION``), measured as every agent is, by
``scripts/psl_dev.py`` (from the repository's root; this script passes its arguments on):

    python3 scripts/reflex_dev.py --sets 4 --rollouts 20 --workers 1
    PYTHONPATH=. python3 scripts/psl_dev.py --agent scripts.reflex_dev:train --sets 4

The rule, fixed before any run: where a side sensor (90 or 45 degrees, sensors 0 and 1 on the
left, 4 and 5 on the right) reads at least the encoder's "close" (500, about 19 mm) and PSL's
command drives forward without already turning away from that side as much, the robot turns
away instead ("turn left" / "turn right" of the teacher's commands). Front sensors are left
alone: they see the cylinders the robot is taught to approach. Variants, by environment:
``REFLEX_SENSORS=side90`` (the 90-degree sensors only) or ``all`` (the front sensors too, each
on its side), ``REFLEX_AWAY=spin`` (spin away in place), ``REFLEX_THRESHOLD`` (another reading).
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

from psl_gym.agents.encoding import DEFAULT_CLOSE_THRESHOLD
from psl_gym.envs.commands import COMMANDS
from psl_gym.experiments.benchmark import TRAINED_AGENTS

THRESHOLD = float(os.environ.get("REFLEX_THRESHOLD", DEFAULT_CLOSE_THRESHOLD))
SENSORS = os.environ.get("REFLEX_SENSORS", "side")
LEFT, RIGHT = {"side90": ((0,), (5,)), "side": ((0, 1), (4, 5)), "all": ((0, 1, 2), (3, 4, 5))}[
    SENSORS
]
AWAY = os.environ.get("REFLEX_AWAY", "turn")  # "turn" or "spin": how the robot steers away


class Reflex:
    """A policy's ``predict`` with the wall reflex over its actions; the rest is the policy's."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.overrides = 0  # stages the reflex changed
        self.turn_left = np.asarray(COMMANDS[f"{AWAY} left"], np.float32)
        self.turn_right = np.asarray(COMMANDS[f"{AWAY} right"], np.float32)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.policy, name)

    def away(self, row: np.ndarray, *, right: bool) -> bool:
        """Whether ``row`` already steers away as the reflex would (turning enough that way)."""
        target = self.turn_right if right else self.turn_left
        turn, wanted = row[0] - row[1], target[0] - target[1]
        return turn * np.sign(wanted) >= abs(wanted)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        observations = np.asarray(observation, np.float64)
        batched = observations.ndim == 2
        actions = np.array(actions, np.float32, copy=True).reshape(-1, 2)
        for row, readings in zip(actions, observations.reshape(-1, 8), strict=True):
            left, right = readings[list(LEFT)].max(), readings[list(RIGHT)].max()
            forward = row.sum() > 0
            if forward and left >= THRESHOLD and left >= right and not self.away(row, right=True):
                row[:] = self.turn_right
                self.overrides += 1
            elif (
                forward and right >= THRESHOLD and right > left and not self.away(row, right=False)
            ):
                row[:] = self.turn_left
                self.overrides += 1
        return (actions if batched else actions[0]), state


def train(demos: Any, **options: Any) -> Reflex:
    """PSL (the benchmark's ``psl``, its options) trained on ``demos``, under the reflex."""
    return Reflex(TRAINED_AGENTS["psl"](demos, **options))


def main() -> None:
    """``scripts/psl_dev.py`` with this learner as its agent, the other arguments as given."""
    sys.argv[1:1] = ["--agent", "scripts.reflex_dev:train"]
    from psl_dev import main as measure  # this script's folder is first on sys.path

    measure()


if __name__ == "__main__":
    main()
