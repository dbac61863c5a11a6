"""The coaching study with a teacher whose decisions the events show (development layouts).

``scripts/coaching_dev.py`` with two things replaced: the demonstrations are those of the
hand-written controllers of ``scripts/event_controller_dev.py``, and the coach knows the task's
step by sight (the simulator's phase and the pose, as a person watching sees them) but steers by
the controllers' rules on what the robot senses. The coach drives whole episodes cleanly on its
own (Tasks 1 and 3). It asks whether coaching beats demonstrations when the teacher's
corrections are learnable; it is no agent or teacher of the benchmark. Every option of
``coaching_dev.py`` applies (Tasks 1 and 3 only):

    PYTHONPATH=.:scripts python3 scripts/coaching_bench_dev.py --tasks KheperaLoad-v0 \\
        KheperaUnload-v0 --runs 4 --rollouts 10 --episodes 10 20 --workers 2
"""

from __future__ import annotations

import math

import coaching_dev
import event_controller_dev as controllers
import numpy as np

from psl_gym.envs.commands import COMMANDS
from psl_gym.experiments import coaching, coaching_study

TURNED_RAD = math.radians(8.0)  # Task 1: the coach spins until this near the way back
FACING_RAD = math.radians(10.0)  # Task 3: ... and until this near facing the cylinder


class SightCoach(coaching.ScriptedCoach):
    """The step by sight, the steering by the robot's IR levels (a coach, for the study)."""

    def __init__(
        self,
        env,
        *,
        deterministic: bool = False,
        foresight_s: float = 0.0,
        steps_in: bool = True,
    ) -> None:
        self.env = env
        self.controller = controllers.CONTROLLERS[env.unwrapped.spec.id]()
        self.deterministic, self.foresight_s, self.quit = True, 0.0, False
        self.steps_in = steps_in  # as the study asks: robot-gated, it comes only when asked
        self.begin_episode()

    def begin_episode(self) -> None:
        self.controller.reset()
        self._watch()

    def take_over(self) -> None:
        self.controller.steered = 0

    def watch(self, observation, action) -> None:
        controller = self.controller
        controller.levels = controller.encoder.observation_event(observation, controller.levels)

    def act(self, observation) -> np.ndarray:
        self.watch(observation, None)
        command = self._command(self.controller.levels, self.env.unwrapped)
        return np.asarray(COMMANDS[command], dtype=np.float32)

    def _command(self, levels, task) -> str:
        controller, phase = self.controller, task.phase
        if phase == "approach":
            return (
                "stop"
                if controller.front(levels) >= controllers.MEDIUM
                else controller.keep(levels)
            )
        if phase in ("loading", "unloading"):
            return "stop"
        if phase == "turn":  # Task 1, loaded
            if task._heading_error(task.layout.load_heading + math.pi) > TURNED_RAD:
                return "spin left"
            controller.steered = 0
            return "stop"
        if phase == "return":
            return controller.keep(levels)
        if phase == "push":
            cylinder = task._unloaded_cylinder()
            if cylinder is None:
                return "stop"
            x, y, _ = task.world.robot_pose
            towards = math.atan2(cylinder[1] - y, cylinder[0] - x)
            facing = task._heading_error(towards) <= FACING_RAD or task._pushed_mm() >= 5.0
            return "slow" if facing else "spin right"
        if phase == "back_away":
            return "back"
        return "spin left"  # turn_away


class ControllerDemonstrations(coaching_study._Teacher):
    """The controllers' demonstrations on the set's seeds, recorded once each as needed."""

    def record(self, seed: int):
        return controllers.controller_demonstrations([(self.env_id, [seed])])


if __name__ == "__main__":
    # the study's jobs look these up at run time (forked workers inherit them)
    coaching_study.ScriptedCoach = SightCoach
    coaching_study._Teacher = ControllerDemonstrations
    coaching_dev.main()
