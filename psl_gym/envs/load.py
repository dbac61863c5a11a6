"""Task 1 of the paper: load a cylinder at the end of a corridor, turn around, drive back."""

from __future__ import annotations

import math

from psl_gym.envs.base import KheperaEnv, TaskStatus

TURNED_RAD = math.radians(30.0)  # heading within this of the way back counts as turned
RETURN_MM = 300.0  # how far back from the loading spot the robot must drive


class KheperaLoadEnv(KheperaEnv):
    """Task 1, loading (the paper's Sect. 4.1).

    ## Description
    A simulated Khepera II (Ø 70 mm) stands in a straight corridor about 14 cm wide that runs
    north; a wooden cylinder (Ø 50 mm) stands near its far end. The robot drives up to the
    cylinder and stops in front of it (at ``layout.load_spot``, about 25 mm short of the
    cylinder). After a human reaction time (0.5-1.5 s) the teacher's hand takes the cylinder
    (0.5 s) and holds it over the robot for 0.5 s while two hands stand at the robot's sides (only
    the side sensors see them; they keep holding it if the robot starts to turn); then the robot
    carries it, invisible to the IR. The robot turns
    around and drives back along the corridor. The IR pattern before and after the turn is the
    same, which is what makes the task temporal.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: wheel speeds as a fraction of ``max_speed``.

    | Num | Action                     | Min | Max |
    |-----|----------------------------|-----|-----|
    | 0   | left wheel speed / max     | -1  | 1   |
    | 1   | right wheel speed / max    | -1  | 1   |

    The env rounds ``action * max_speed`` to the integer native units (8 mm/s each) the robot
    executes. Values outside [-1, 1], anything but two real numbers (ints or floats; strings,
    complex numbers, bools), NaN, inf or a wrong shape raise ``ValueError`` and change nothing.
    Wheels accelerate at most 100 units/s per second.

    ## Observation Space
    ``Box(0, 1023, (8,), float32)``: the raw IR proximity readings, higher = closer (1023 at
    8 mm, about 450 at 20 mm, 80 at 100 mm; a per-sensor residual of 20-150 far away).

    | Num | Sensor              | Num | Sensor          |
    |-----|---------------------|-----|-----------------|
    | 0   | left (90°)          | 4   | right 45°       |
    | 1   | left 45°            | 5   | right (90°)     |
    | 2   | front-left          | 6   | rear-right      |
    | 3   | front-right         | 7   | rear-left       |

    ## Rewards
    The sum of ``info["reward_terms"]``: ``progress`` +1 per phase reached for the first time,
    ``approach`` +0.01 per mm closer to the loading spot (in ``approach``) or to the end of the way
    back (in ``return``), ``success`` +10, ``failure`` -10, ``collision`` -0.5 per step touching
    a wall, ``time`` -0.01 per step.

    ## Phases (``info["phase"]``, in order)
    ``approach`` (drive to the cylinder), ``loading`` (the hand has started), ``turn`` (loaded:
    turn around), ``return`` (drive back), ``done``; ``failed`` if the cylinder is pushed more than
    80 mm from where it stood before it is loaded.

    ## Starting State
    The robot faces north (±0.1 rad) about 650 mm before the cylinder (±40 mm); walls, corridor
    centre and cylinder vary by a few cm per episode unless ``vary_layout=False``.

    ## Episode End
    Terminated on success (back 300 mm from the loading spot, loaded, facing south within 30°)
    or failure; truncated after 600 steps (60 s) by the registered time limit. After termination
    ``step()`` raises ``gymnasium.error.ResetNeeded`` until ``reset()``.

    ## Rendering
    ``render()`` draws the arena from above: walls, cylinders, the hands, the robot and its
    sensor cones shaded by their readings. ``"rgb_array"`` frames are always 160 x 600 px (width
    x height; ``render_size_px``) at 0.47 px per mm, the arena centred, so videos
    (``gymnasium.wrappers.RecordVideo``) can be encoded; ``"human"`` shows them in a window at
    10 fps. Needs pygame (``pip install 'psl-gym[render]'``). ``get_keys_to_action()`` maps the
    keys of :mod:`psl_gym.envs.commands` to their actions for ``gymnasium.utils.play.play(env,
    noop=np.zeros(2, np.float32))``.

    ## Arguments
    ``render_mode`` (None, "human", "rgb_array"), ``max_speed`` (native units, default 20 =
    160 mm/s), ``vary_layout`` (default True), ``ir_noise`` (half-width of the uniform relative IR
    noise, default 0.1), ``wheel_noise`` (relative std of each wheel's ground speed per 0.1 s,
    default 0; a slipping wheel slows at most to a standstill, never turns backwards).

    ## Example
    >>> import gymnasium as gym
    >>> env = gym.make("psl_gym:KheperaLoad-v0")
    >>> observation, info = env.reset(seed=42)
    >>> observation.shape, info["phase"], info["carrying"]
    ((8,), 'approach', False)
    >>> observation, reward, terminated, truncated, info = env.step([0.5, 0.5])
    >>> info["command"]
    (10, 10)
    >>> env.close()
    """

    layout_name = "load"
    render_size_px = (160, 600)
    render_px_per_mm = 0.47
    PHASES = ("approach", "loading", "turn", "return", "done")

    def _task_update(self) -> TaskStatus:
        world, layout = self.world, self.layout
        if self.phase in ("approach", "loading") and not world.carrying:
            if self._cylinder_knocked_away():
                return TaskStatus("failed", failed=True)
            return TaskStatus("loading" if self._hands_acting("load") else "approach")
        way_back = layout.load_heading + math.pi
        turned = self._heading_error(way_back) <= TURNED_RAD
        if self.phase in ("approach", "loading", "turn") and not turned:
            return TaskStatus("turn")
        back_mm = self._back_from_load_spot()
        if back_mm >= RETURN_MM and turned:
            return TaskStatus("done", success=True)
        return TaskStatus("return")

    def _back_from_load_spot(self) -> float:
        """How far (mm) the robot is from the loading spot along the way back."""
        x, y, _ = self.world.robot_pose
        spot, heading = self.layout.load_spot, self.layout.load_heading
        return -((x - spot[0]) * math.cos(heading) + (y - spot[1]) * math.sin(heading))

    def _goal_point(self) -> tuple[float, float] | None:
        if self.phase == "approach":
            return self.layout.load_spot
        if self.phase == "return":
            return self.layout.route[-1]
        return None
