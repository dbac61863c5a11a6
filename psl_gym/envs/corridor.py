"""Task 2 of the paper: drive along corridors, taking the turns, without hitting the walls."""

from __future__ import annotations

from psl_gym.envs.base import KheperaEnv, TaskStatus


class KheperaCorridorEnv(KheperaEnv):
    """Task 2, corridor driving (the paper's Sect. 4.1).

    ## Description
    A simulated Khepera II (Ø 70 mm) drives one lap, anticlockwise, round an L-shaped loop of
    corridors about 14 cm wide (outer size about 1.1 m x 1.0 m): five left turns and one right
    turn. No cylinders, no teacher's hands. The corners, in driving order, are
    ``layout.turn_points``; ``layout.route`` is the corners followed by the start point.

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
    The sum of ``info["reward_terms"]``: ``progress`` +1 per way point of ``layout.route`` passed
    in order (within 70 mm) and +1 for the phase ``done``, ``approach`` +0.01 per mm closer to the
    next way point, ``success`` +10, ``collision`` -0.5 per step touching a wall, ``time`` -0.01
    per step (``failure`` is always 0).

    ## Phases (``info["phase"]``, in order)
    ``drive``, ``done``. ``env.unwrapped.next_waypoint`` counts the way points passed.

    ## Starting State
    In the middle of the loop's bottom corridor facing east (±0.1 rad, ±40 mm); every corridor
    segment shifts by up to 3 cm and every wall by up to 8 mm per episode unless
    ``vary_layout=False``.

    ## Episode End
    Terminated on success (back at the start point after passing every corner in order);
    truncated after 1200 steps (2 min) by the registered time limit. After termination
    ``step()`` raises ``gymnasium.error.ResetNeeded`` until ``reset()``.

    ## Rendering
    ``render()`` draws the arena from above: the walls, the robot and its sensor cones shaded by
    their readings. ``"rgb_array"`` frames are always 600 x 560 px (width x height;
    ``render_size_px``) at 0.44 px per mm, the arena centred, so videos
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
    >>> env = gym.make("psl_gym:KheperaCorridor-v0")
    >>> observation, info = env.reset(seed=42)
    >>> info["phase"], len(env.unwrapped.layout.turn_points)
    ('drive', 6)
    >>> observation, reward, terminated, truncated, info = env.step([1.0, 1.0])
    >>> info["command"], info["collision"]
    ((20, 20), False)
    >>> env.close()
    """

    layout_name = "corridor"
    render_size_px = (600, 560)
    render_px_per_mm = 0.44
    PHASES = ("drive", "done")

    def _task_update(self) -> TaskStatus:
        route = self.layout.route
        passed = self._reach_waypoints(route)
        if self.next_waypoint == len(route):
            return TaskStatus("done", success=True, progress=passed)
        return TaskStatus("drive", progress=passed)

    def _goal_point(self) -> tuple[float, float] | None:
        route = self.layout.route
        return route[self.next_waypoint] if self.next_waypoint < len(route) else None
