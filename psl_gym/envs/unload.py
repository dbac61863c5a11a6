"""Task 3 of the paper: unload in a corner, push the cylinder ~10 cm, back away, turn away."""

from __future__ import annotations

import math

from psl_gym.envs.base import KheperaEnv, TaskStatus

TURNED_AWAY_RAD = math.radians(90.0)  # heading at least this far from the cylinder's direction


class KheperaUnloadEnv(KheperaEnv):
    """Task 3, unloading (the paper's Sect. 4.1).

    ## Description
    A simulated Khepera II (Ø 70 mm) carrying a wooden cylinder (Ø 50 mm, invisible to its IR)
    drives south along a corridor about 14 cm wide to a corner where the corridor turns right
    (west) into a short blind corridor, the pile. It stops in the corner (``layout.unload_spot``,
    facing ``layout.unload_heading`` = south, within 50 mm and 35°). After a human reaction time
    (0.5-1.5 s) the teacher's hand reaches to the robot's right side (0.5 s), puts the cylinder
    down 80 mm to the right of the robot's centre and stays beside it for 1 s
    (``world.hands.unload_point`` is where it stands). The robot then turns right to face it,
    pushes it straight on by about 10 cm (at least 70 mm), backs away (50 mm clear) and turns
    away from it (at least 90°) to go for another object.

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
    ``Box(0, 1023, (8,), float32)``: the raw IR proximity readings, higher = closer.

    | Num | Sensor              | Num | Sensor          |
    |-----|---------------------|-----|-----------------|
    | 0   | left (90°)          | 4   | right 45°       |
    | 1   | left 45°            | 5   | right (90°)     |
    | 2   | front-left          | 6   | rear-right      |
    | 3   | front-right         | 7   | rear-left       |

    ## Rewards
    The sum of ``info["reward_terms"]``: ``progress`` +1 per phase reached for the first time,
    ``approach`` +0.01 per mm closer to the unload spot (in ``approach``), ``success`` +10,
    ``collision`` -0.5 per step touching a wall, ``time`` -0.01 per step (``failure`` is always 0).

    ## Phases (``info["phase"]``, in order)
    ``approach``, ``unloading`` (the hand has started), ``push``, ``back_away``, ``turn_away``,
    ``done``.

    ## Starting State
    Loaded, facing south (±0.1 rad) about 420 mm (±40 mm) north of the corner; the corridors
    shift by up to 3 cm and the walls by up to 8 mm per episode unless ``vary_layout=False``.

    ## Episode End
    Terminated on success (turned away after pushing and backing away); truncated after 600
    steps (60 s) by the registered time limit. After termination ``step()`` raises
    ``gymnasium.error.ResetNeeded`` until ``reset()``.

    ## Rendering
    ``render()`` draws the arena from above: walls, cylinders, the hands, the robot and its
    sensor cones shaded by their readings. ``"rgb_array"`` frames are always 416 x 600 px (width
    x height; ``render_size_px``) at 0.62 px per mm, the arena centred, so videos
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
    >>> env = gym.make("psl_gym:KheperaUnload-v0")
    >>> observation, info = env.reset(seed=42)
    >>> info["phase"], info["carrying"]
    ('approach', True)
    >>> observation, reward, terminated, truncated, info = env.step([0.5, 0.5])
    >>> env.close()
    """

    layout_name = "unload"
    render_size_px = (416, 600)
    render_px_per_mm = 0.62
    PHASES = ("approach", "unloading", "push", "back_away", "turn_away", "done")

    def _task_update(self) -> TaskStatus:
        phase = self._unloading_phase(before="approach")
        if phase:
            return TaskStatus(phase)
        cylinder = self._unloaded_cylinder()
        x, y, _ = self.world.robot_pose
        towards = math.atan2(cylinder[1] - y, cylinder[0] - x)
        if self._heading_error(towards) >= TURNED_AWAY_RAD:
            return TaskStatus("done", success=True)
        return TaskStatus("turn_away")

    def _goal_point(self) -> tuple[float, float] | None:
        return self.layout.unload_spot if self.phase == "approach" else None
