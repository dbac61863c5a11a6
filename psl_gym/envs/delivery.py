"""Task 4 of the paper (Fig. 1): load, drive the corridors to the unload corner, unload, push."""

from __future__ import annotations

from psl_gym.envs.base import KheperaEnv, TaskStatus


class KheperaDeliveryEnv(KheperaEnv):
    """Task 4, delivery: Tasks 1-3 composed along the route of the paper's Fig. 1.

    ## Description
    A simulated Khepera II (Ø 70 mm) starts at the bottom of corridor A (about 14 cm wide,
    running north) and drives up to the wooden cylinder (Ø 50 mm) at the loading position
    (``layout.load_spot``). The teacher's hands load it as in ``KheperaLoad-v0`` (0.5-1.5 s
    reaction time, 0.5 s reach, 0.5 s with hands at the robot's sides). The robot turns around,
    drives back down A, turns left into corridor B going east, takes the right turn at the
    *turn* position (``layout.turn_points[1]``) into corridor C going south, and stops in the
    unload corner at C's end (``layout.unload_spot``, facing south), where C turns right into
    the blind pile corridor. The hand puts the cylinder down to the robot's right as in
    ``KheperaUnload-v0``; the robot turns to it, pushes it about 10 cm (at least 70 mm) and backs
    away (50 mm clear). At the turn the robot, no longer seeing the right wall behind it, sees
    what it sees in the unload corner: the paper's PSL could not tell the two apart.
    ``layout.route`` is start, load spot, the corner at A's bottom, the turn, the unload spot.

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
    The sum of ``info["reward_terms"]``: ``progress`` +1 per phase reached for the first time and
    +1 per way point passed while delivering (A's bottom corner, the turn, the unload corner),
    ``approach`` +0.01 per mm closer to the load spot or the next way point, ``success`` +10,
    ``failure`` -10, ``collision`` -0.5 per step touching a wall, ``time`` -0.01 per step.

    ## Phases (``info["phase"]``, in order)
    ``approach_load``, ``loading``, ``deliver``, ``unloading``, ``push``, ``back_away``, ``done``;
    ``failed`` if the cylinder is pushed more than 80 mm from where it stood before loading.

    ## Starting State
    Facing north (±0.1 rad) 150 mm (±40 mm) above A's bottom corner, about 565 mm before the
    loading spot; corridors shift by up to 3 cm, walls by up to 8 mm and the cylinder by up to
    3 cm per episode unless ``vary_layout=False``.

    ## Episode End
    Terminated on success (backed away from the pushed cylinder) or failure; truncated after
    1800 steps (3 min) by the registered time limit. After termination ``step()`` raises
    ``gymnasium.error.ResetNeeded`` until ``reset()``.

    ## Rendering
    ``render()`` draws the arena from above: walls, cylinders, the hands, the robot and its
    sensor cones shaded by their readings. ``"rgb_array"`` frames are always 400 x 600 px (width
    x height; ``render_size_px``) at 0.34 px per mm, the arena centred, so videos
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
    >>> env = gym.make("psl_gym:KheperaDelivery-v0")
    >>> observation, info = env.reset(seed=42)
    >>> info["phase"], env.unwrapped.layout.turn_points[1] == env.unwrapped.layout.route[3]
    ('approach_load', True)
    >>> observation, reward, terminated, truncated, info = env.step([0.5, 0.5])
    >>> env.close()
    """

    layout_name = "delivery"
    render_size_px = (400, 600)
    render_px_per_mm = 0.34
    PHASES = ("approach_load", "loading", "deliver", "unloading", "push", "back_away", "done")

    def _task_update(self) -> TaskStatus:
        world = self.world
        if world.hands.loads == 0 and not world.carrying:
            if self._cylinder_knocked_away():
                return TaskStatus("failed", failed=True)
            return TaskStatus("loading" if self._hands_acting("load") else "approach_load")
        passed = self._reach_waypoints(self._delivery_waypoints()) if world.carrying else 0
        phase = self._unloading_phase(before="deliver")
        if phase:
            return TaskStatus(phase, progress=passed)
        return TaskStatus("done", success=True)

    def _delivery_waypoints(self) -> tuple[tuple[float, float], ...]:
        return self.layout.route[2:5]  # A's bottom corner, the turn, the unload spot

    def _goal_point(self) -> tuple[float, float] | None:
        if self.phase == "approach_load":
            return self.layout.load_spot
        waypoints = self._delivery_waypoints()
        if self.phase == "deliver" and self.next_waypoint < len(waypoints):
            return waypoints[self.next_waypoint]
        return None
