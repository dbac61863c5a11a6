"""A hand-written Task 2 controller that sees only PSL's events: what these events allow.

It reads the IR as the PSL agent's encoder does (far / medium / close per sensor, with
hysteresis) and knows the lap's turns in order (left, left, right, left, left, left), as a
person who was shown the loop would; it sends the teacher's keyboard commands. It is no agent
of the benchmark: it probes whether clean corridor driving can be done from these events at all
(development layouts; nothing is chosen on test layouts).

    PYTHONPATH=. python3 scripts/event_controller_dev.py --layouts 40
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from psl_gym.agents.encoding import FAR, EventEncoder
from psl_gym.envs.commands import COMMANDS
from psl_gym.envs.registration import make_env
from psl_gym.experiments import benchmark, protocol

TURNS = ("left", "left", "right", "left", "left", "left")  # Task 2's lap, anticlockwise
BACK_STAGES = 3  # at a corner it backs up this long before it spins
LEFT, LEFT_45, FRONT_LEFT, FRONT_RIGHT, RIGHT_45, RIGHT = range(6)


class EventController:
    """Reactive corridor keeping plus a corner count, on thresholded IR only."""

    def __init__(self, side_reacts_at: int) -> None:
        self.encoder = EventEncoder()
        self.side_reacts_at = side_reacts_at  # the level of a side sensor that steers away
        self.reset()

    def reset(self) -> None:
        self.levels = None
        self.corner = 0
        self.spinning = 0  # stages spun at this corner
        self.steered = 0  # net stages steered right (negative: left) since the heading was set

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        self.levels = self.encoder.observation_event(observation, self.levels)
        return np.asarray(COMMANDS[self._command(self.levels)], np.float32), state

    def _command(self, levels: tuple[int, ...]) -> str:
        turn = TURNS[self.corner % len(TURNS)]
        front = max(levels[FRONT_LEFT], levels[FRONT_RIGHT])
        if self.spinning or front > FAR:
            self.spinning += 1
            if self.spinning <= BACK_STAGES:  # it comes to the wall too fast to spin there
                return "back"
            if front == FAR and self.spinning >= BACK_STAGES + 3:  # the new corridor is ahead
                self.spinning = self.steered = 0
                self.corner += 1
                return "forward"
            return f"spin {turn}"
        if levels[LEFT_45] > FAR or levels[LEFT] >= self.side_reacts_at:
            self.steered += 1  # stages steered right, net: to be steered back
            return "turn right"
        if levels[RIGHT_45] > FAR or levels[RIGHT] >= self.side_reacts_at:
            self.steered -= 1
            return "turn left"
        if self.steered:  # the wall is out of view: steer the heading back by as much
            back = "turn left" if self.steered > 0 else "turn right"
            self.steered -= 1 if self.steered > 0 else -1
            return back
        return "forward"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=40)
    parser.add_argument("--side-level", type=int, default=1, help="1 medium, 2 close")
    args = parser.parse_args()
    env = make_env(protocol.CORRIDOR)
    controller = EventController(args.side_level)
    seeds = protocol.layout_seeds(protocol.CORRIDOR, 0, args.layouts, kind="development")
    outcomes = [benchmark.play(env, controller, seed) for seed in seeds]
    env.close()
    n = len(outcomes)
    print(
        json.dumps(
            {
                "layouts": n,
                "side_level": args.side_level,
                "success": sum(o.success for o in outcomes) / n,
                "clean": sum(o.clean_success for o in outcomes) / n,
                "contact_stages_per_rollout": sum(o.contact_stages for o in outcomes) / n,
                "contact_per_min": round(
                    sum(o.contact_stages for o in outcomes) / sum(o.steps for o in outcomes) * 600,
                    1,
                ),
                "final_phases": sorted({o.final_phase for o in outcomes}),
            }
        )
    )


if __name__ == "__main__":
    main()
