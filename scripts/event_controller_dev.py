"""Hand-written controllers that see only PSL's events: what these events allow, per task.

Each reads the IR as the PSL agent's encoder does (far / medium / close per sensor, with
hysteresis) and sends the teacher's keyboard commands. Each knows its task's script, as a person
who was shown the task would: Task 1 approach, wait for the hands, turn round, drive back;
Task 2 the lap's turns in order (left, left, right, left, left, left); Task 3 approach, wait for
the hand, face the cylinder, push, back away, turn away. They keep to a corridor by steering away
from a side that reads "medium" (or a 45-degree sensor that does) and steering back as long
once it is out of view, and they time what the IR cannot show by counting stages. They are no
agents of the benchmark: they probe whether the tasks can be done from these events at all, and
(``--psl``) whether PSL learns them from a teacher whose decisions the events show. Every count
below was set on development layouts of run seed 0; nothing is chosen on test layouts.

    PYTHONPATH=. python3 scripts/event_controller_dev.py KheperaLoad-v0 --layouts 40
    PYTHONPATH=. python3 scripts/event_controller_dev.py KheperaUnload-v0 --seed 1 --psl
"""

from __future__ import annotations

import argparse
import json
from collections import Counter

import numpy as np

from psl_gym.agents.encoding import CLOSE, FAR, MEDIUM, EventEncoder
from psl_gym.cli.common import add_kwargs_argument
from psl_gym.data.datasets import Demonstrations
from psl_gym.envs.commands import COMMANDS
from psl_gym.envs.registration import make_env
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import fit_contexts, recognize_demonstrations
from psl_gym.experiments.training import fit_psl

TURNS = ("left", "left", "right", "left", "left", "left")  # Task 2's lap, anticlockwise
BACK_STAGES = 3  # at a corner it backs up this long before it spins
LEFT, LEFT_45, FRONT_LEFT, FRONT_RIGHT, RIGHT_45, RIGHT = range(6)
TURN_ROUND_STAGES = 11  # "spin left" for 180 degrees, from standing
QUARTER_STAGES = 5  # a spin of 90 degrees, from standing
WAIT_STAGES = 15  # Task 1: after the hands have gone, as the teacher waits 1-2 s
HAND_GONE_STAGES = 10  # Task 3: after the hand let go, it stays beside the cylinder 1 s
PUSH_STAGES = 15  # "slow" (80 mm/s): about 10 cm once the cylinder is reached
BACK_AWAY_STAGES = 10
TURN_AWAY_STAGES = 8


class EventController:
    """Corridor keeping on thresholded IR, and a task script of steps."""

    def __init__(self, side_reacts_at: int = CLOSE, cruise: str = "slow") -> None:
        self.encoder = EventEncoder()
        self.side_reacts_at = side_reacts_at  # the level of a side sensor that steers away
        self.cruise = cruise
        self.reset()

    def reset(self) -> None:
        self.levels: tuple[int, ...] | None = None
        self.steered = 0  # net stages steered right (negative: left) since the heading was set
        self.step = 0  # the script's step
        self.count = 0  # stages in this step

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        self.levels = self.encoder.observation_event(observation, self.levels)
        return np.asarray(COMMANDS[self._command(self.levels)], np.float32), state

    def keep(self, levels: tuple[int, ...]) -> str:
        """Steer away from a wall in view; once it is out of view, steer back as long."""
        if levels[LEFT_45] > FAR or levels[LEFT] >= self.side_reacts_at:
            self.steered += 1
            return "turn right"
        if levels[RIGHT_45] > FAR or levels[RIGHT] >= self.side_reacts_at:
            self.steered -= 1
            return "turn left"
        if self.steered:
            command = "turn left" if self.steered > 0 else "turn right"
            self.steered -= 1 if self.steered > 0 else -1
            return command
        return self.cruise

    def _command(self, levels: tuple[int, ...]) -> str:
        """The current step's command; a step that returns None is over."""
        while self.step < len(self.STEPS):
            command = getattr(self, self.STEPS[self.step])(levels)
            if command is not None:
                self.count += 1
                return command
            self.step, self.count = self.step + 1, 0
        return "stop"

    def front(self, levels: tuple[int, ...]) -> int:
        return max(levels[FRONT_LEFT], levels[FRONT_RIGHT])

    def hold(self, command: str, stages: int) -> str | None:
        return None if self.count >= stages else command


class LoadController(EventController):
    STEPS = ("approach", "wait_for_hands", "wait_hands_gone", "wait", "turn_round", "drive_back")

    def approach(self, levels):
        return None if self.front(levels) >= MEDIUM else self.keep(levels)

    def wait_for_hands(self, levels):
        return None if CLOSE in (levels[LEFT], levels[RIGHT]) else "stop"

    def wait_hands_gone(self, levels):
        return None if CLOSE not in (levels[LEFT], levels[RIGHT]) else "stop"

    def wait(self, levels):
        return self.hold("stop", WAIT_STAGES)

    def turn_round(self, levels):
        self.steered = 0
        return self.hold("spin left", TURN_ROUND_STAGES)

    def drive_back(self, levels):
        return self.keep(levels)


class UnloadController(EventController):
    STEPS = ("approach", "wait_for_hand", "wait_hand_gone", "face", "push", "back", "turn_away")

    def approach(self, levels):
        return None if self.front(levels) >= MEDIUM else self.keep(levels)

    def wait_for_hand(self, levels):
        return None if levels[RIGHT] == CLOSE else "stop"

    def wait_hand_gone(self, levels):  # the cylinder it puts down reads "medium"
        if levels[RIGHT] == CLOSE:
            self.count = 0
        return self.hold("stop", HAND_GONE_STAGES)

    def face(self, levels):
        return self.hold("spin right", QUARTER_STAGES)

    def push(self, levels):
        return self.hold("slow", PUSH_STAGES)

    def back(self, levels):
        return self.hold("back", BACK_AWAY_STAGES)

    def turn_away(self, levels):
        return self.hold("spin left", TURN_AWAY_STAGES)


class CorridorController(EventController):
    """Task 2: at a wall ahead it backs up and spins 90 degrees, the lap's turns in order."""

    STEPS = ("drive",)
    TURNS = TURNS

    def reset(self) -> None:
        super().reset()
        self.corner = 0
        self.spinning = 0  # stages spun at this corner

    def drive(self, levels):
        if self.spinning or self.front(levels) > FAR:
            self.spinning += 1
            if self.spinning <= BACK_STAGES:  # it comes to the wall too fast to spin there
                return "back"
            if self.spinning > BACK_STAGES + QUARTER_STAGES:  # the new corridor is ahead
                self.spinning = self.steered = 0
                self.corner += 1
                return self.cruise
            return f"spin {self.TURNS[self.corner % len(self.TURNS)]}"
        return self.keep(levels)


class DeliveryController(LoadController, UnloadController, CorridorController):
    """Task 4: Task 1's steps, the two corners to the unload corner, then Task 3's steps."""

    STEPS = (*LoadController.STEPS[:-1], "deliver", *UnloadController.STEPS[1:])
    TURNS = ("left", "right")  # A's bottom, then the turn

    approach = LoadController.approach

    def deliver(self, levels):
        if self.corner < len(self.TURNS):
            return self.drive(levels)
        return UnloadController.approach(self, levels)  # C's end: the unload corner


CONTROLLERS = {
    protocol.LOAD: LoadController,
    protocol.CORRIDOR: CorridorController,
    protocol.UNLOAD: UnloadController,
    protocol.DELIVERY: DeliveryController,
}


def controller_demonstrations(seeds_by_env) -> Demonstrations:
    """The controllers' episodes on demonstration seeds, as the teacher's would be recorded."""
    return benchmark.demonstrations(seeds_by_env, lambda env_id, env: CONTROLLERS[env_id]())


def set_demonstrations(
    env_id: str, set_index: int, run_seed: int, source: str = "controller"
) -> Demonstrations:
    """A set's paper-scale demonstrations for ``env_id`` (Task 4: Tasks 1-3's and its own), by
    the controllers or (``source="teacher"``) by the scripted teacher."""
    seeds = [
        (task, protocol.demonstration_seeds(task, set_index, count, run_seed))
        for task, count in protocol.training_demonstrations(env_id)
    ]
    if source == "controller":
        return controller_demonstrations(seeds)
    return benchmark.demonstrations(seeds)


def learners(
    env_id: str, set_index: int, run_seed: int, options: dict | None = None
) -> tuple[dict[str, object], dict]:
    """PSL (and on Task 4 the two-layer agent) trained on the controllers' paper-scale
    demonstrations of a set, and the two-layer agent's recognition of held-out controller
    episodes (development layout seeds) against their phases. ``options``: the two-layer
    agent's (``ContextAgent`` settings)."""
    demos = set_demonstrations(env_id, set_index, run_seed)
    players: dict[str, object] = {"psl": fit_psl(demos)}
    recognition = {}
    if env_id == protocol.DELIVERY:
        agent = players["psl-contexts"] = fit_contexts(demos, **(options or {}))
        for task in protocol.TASKS:
            held = protocol.layout_seeds(task, set_index, 5, run_seed, kind="development")
            after = 0.0 if task == protocol.DELIVERY else 2.0
            score = recognize_demonstrations(
                agent, controller_demonstrations([(task, held)]), after_s=after
            )
            recognition[task] = round(score["accuracy"], 3)
    return players, recognition


def summary(outcomes: list) -> dict[str, object]:
    n = len(outcomes)
    return {
        "rollouts": n,
        "success": round(sum(o.success for o in outcomes) / n, 3),
        "clean": round(sum(o.clean_success for o in outcomes) / n, 3),
        "contact_per_min": round(
            sum(o.contact_stages for o in outcomes) / sum(o.steps for o in outcomes) * 600, 1
        ),
        "failed_in": dict(Counter(o.final_phase for o in outcomes if not o.success)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id", choices=sorted(CONTROLLERS))
    parser.add_argument("--layouts", type=int, default=40, help="per set")
    parser.add_argument("--sets", type=int, default=1, help="with --psl: demonstration sets")
    parser.add_argument("--seed", type=int, default=0, help="run seed: other sets and layouts")
    parser.add_argument("--side-level", type=int, default=CLOSE, help="1 medium, 2 close")
    parser.add_argument("--cruise", choices=("slow", "forward"), default="slow")
    parser.add_argument(
        "--psl",
        action="store_true",
        help="also train PSL (Task 4: and the two-layer agent) on the controllers' demonstrations",
    )
    add_kwargs_argument(
        parser,
        "--option",
        "with --psl on Task 4: a two-layer agent setting (JSON), repeatable",
        "NAME=VALUE",
    )
    args = parser.parse_args()
    controller = CONTROLLERS[args.env_id](args.side_level, args.cruise)
    by_agent: dict[str, list] = {}
    for set_index in range(args.sets):
        seeds = protocol.layout_seeds(
            args.env_id, set_index, args.layouts, args.seed, kind="development"
        )
        players: dict[str, object] = {"controller": controller}
        if args.psl:
            trained, recognition = learners(args.env_id, set_index, args.seed, dict(args.option))
            players.update(trained)
            if recognition:
                print(json.dumps({"set": set_index, "recognition": recognition}))
        for name, player in players.items():
            env = make_env(args.env_id)
            try:
                outcomes = [benchmark.play(env, player, seed) for seed in seeds]
            finally:
                env.close()
            by_agent.setdefault(name, []).extend(outcomes)
    for name, outcomes in by_agent.items():
        print(json.dumps({"task": args.env_id, "agent": name, **summary(outcomes)}))


if __name__ == "__main__":
    main()
