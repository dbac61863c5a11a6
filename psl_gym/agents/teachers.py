"""Scripted teachers for Tasks 1-4: a person at the robot's keyboard, watching it from above.

What it sees. Not what the robot senses: it never reads the IR observation ``predict`` is given
(only its shape, to answer in kind), so no choice of the learner's event encoder changes a
demonstration. Like the paper's teacher (Sect. 4.1) it watches the arena from above: each stage
it sees the robot's pose and motion and the cylinders on the floor, each position with a
person's error of judgement (normal, drawn every stage: ``POSITION_NOISE_MM`` per coordinate,
``HEADING_NOISE_RAD`` for the heading). The corridors and spots of the layout it sees through
the same error, as the robot's place relative to them. It sees its own hands at work (waiting,
reaching, placing; whether the cylinder is on the robot), as a person sees what its hands do.

When it acts. It sees all this a reaction time late (``REACTION_S``, drawn per demonstration)
and decides on what it saw then; as a person knows which keys it has pressed since and how the
robot answers them, it expects the robot to have moved as those keys drive it (wheels that speed
up and slow down at their rate, no slip), and it lets go of a key when, letting go now, the
robot would settle where it wants it (``SETTLE_STAGES``). So its steering is smooth, while what
the world does (the hands finishing, the cylinder sliding) reaches its decisions a reaction time
late. It knows when its own hands have put the cylinder on the robot, and it presses the turn
key ``TURN_AFTER_PLACING_S`` after that (drawn per demonstration): "one or two seconds passed
before the teacher issued a turning command" (Sect. 4.1). The hands withdraw within about a
second of taking the cylinder (``psl_gym.envs.world.hands``), so the robot waits with them gone
and sees the same pattern before the turn as right after it: the task's difficulty.

What it does. It latches one of the keyboard commands of :data:`COMMANDS` and keeps it until the
situation wants another:

- Along a corridor it aims at the point ``LOOKAHEAD_MM`` ahead on the corridor's middle line;
  it steers ("turn left" / "turn right") once the robot would point more than ``STEER_ON_RAD``
  away from that point, until within ``STEER_OFF_RAD``; farther off than ``SPIN_ABOVE_RAD`` it
  spins on the spot. Corners come out of the same rule, the aim point going round them.
- It drives at full speed ("forward") and slows down ("slow") ``SLOW_WITHIN_MM`` before a stop:
  ``STOP_GAP_MM`` short of the cylinder (drawn per demonstration), in the unload corner at its
  middle. If its hands do not come (the stop missed the spot), it backs up and tries again.
  It lets go of a spin key ("stop") before it presses the next key.
- Task 1: after loading it spins round anticlockwise and drives back. Task 3: after unloading it
  turns right to the cylinder, pushes it along the pile corridor until it sees it ``PUSH_MM``
  from where the hand put it (drawn per demonstration: the paper's distance, "about 10
  centimeters", was not controlled), backs away until ``BACK_AWAY_CLEAR_MM`` clear and turns
  away. Should the cylinder slide off the robot's nose and the robot pass it (``SLID_OFF_RAD``),
  it backs up behind it, turns to it and pushes it on (``REPUSH_EXTRA_MM`` further, to be sure).
  Where backing would touch a wall (``BACK_WALL_LOOK_S``), it first turns the robot along the
  pile corridor.
  Task 2 is one lap of the loop; Task 4 is Tasks 1 and 3 joined by Fig. 1's corridors.

Speed. Its rules are set for the robot's default speed profile (``max_speed`` 20 = 160 mm/s)
and work slower; a faster robot carries it into the walls of the 14 cm corridors, as it would a
person (on 10 development seeds a task, recording: clean at 10 and 20 in 40 of 40 episodes, at
40 in 22 of 40, at 127 in none), so :func:`make_teacher` warns above the default.

Mistakes. With ``predict(..., deterministic=False)`` (how ``psl-gym record`` calls it) it now
and then presses a wrong steering key while cruising along a corridor (``MISTAKE_RATE`` per
stage, only near the middle and away from corners and stops), holds it ``MISTAKE_S`` and then
corrects it by its ordinary rules, on every task: the paper's teacher mistakes "often helped the
robot to recover" (Sect. 4.1). ``deterministic=True`` (evaluation) makes none; the perception
error and the reaction time stay. ``teacher.mistakes`` counts an episode's wrong steers.

Every draw comes from the teacher's own generator, seeded at each episode start from the env's
``np_random``: an episode is fully determined by its reset seed.

>>> import gymnasium as gym
>>> env = gym.make("psl_gym:KheperaLoad-v0")
>>> teacher = make_teacher(env)
>>> observation, info = env.reset(seed=3)
>>> commands = []
>>> for stage in range(4):
...     action, _ = teacher.predict(observation, deterministic=True)
...     commands.append(command_name(action, env.unwrapped.max_speed))
...     observation, reward, terminated, truncated, info = env.step(action)
>>> commands  # up the corridor towards the cylinder
['forward', 'forward', 'forward', 'forward']
>>> env.close()
"""

from __future__ import annotations

import contextlib
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from psl_gym.envs.commands import COMMANDS  # the keyboard's command set: the one definition
from psl_gym.envs.khepera import DEFAULT_MAX_SPEED, STAGE_DURATION_S, native_speeds
from psl_gym.envs.world.geometry import angle_difference, circle_clear, wrap_angle
from psl_gym.envs.world.layouts import CYLINDER_RADIUS_MM
from psl_gym.envs.world.robot import ROBOT_RADIUS_MM, DifferentialDrive

# A person's error of judgement, watching a 1 m arena from above (ASSUMPTION: a few mm and deg).
POSITION_NOISE_MM = 3.0  # std of each coordinate it sees (robot, cylinders)
HEADING_NOISE_RAD = math.radians(2.0)  # std of the robot's heading as it sees it
REACTION_S = (0.2, 0.4)  # a person's reaction time: how late it sees, drawn per demonstration
MISTAKE_RATE = 0.03  # chance per cruising stage of a wrong steer: one per ~3 s of cruising
MISTAKE_S = (0.2, 0.4)  # how long a wrong key is held before the teacher corrects it
LOOKAHEAD_MM = 120.0  # it aims at the corridor's middle this far (about two robot lengths) ahead
# It steers once the robot would point this far off its aim (a robot parallel to the corridor
# about 2 cm off the middle, or on it and 10 degrees off its direction) ...
STEER_ON_RAD = math.radians(10.0)
STEER_OFF_RAD = math.radians(3.0)  # ... and lets go of the key this close
SPIN_ABOVE_RAD = math.radians(60.0)  # farther off than this it spins on the spot
SPIN_LET_GO_RAD = math.radians(9.0)  # half a stage of spinning (17.5 deg): as close as keys get
SETTLE_STAGES = 2  # the wheels take up to 0.2 s to follow a key (100 units/s per second)
SLOW_WITHIN_MM = 150.0  # it slows down this far before a stop
STOP_GAP_MM = (10.0, 30.0)  # robot to cylinder when stopped for loading, drawn per demonstration
STOP_COAST_MM = 4.0  # "stop" at the slow speed (80 mm/s): the wheels take 0.1 s to stop
CRUISE_CLEAR_MM = 150.0  # mistakes only this far from a corner or a stop, ...
CRUISE_OFFSET_MM = 20.0  # ... and this close to the corridor's middle
TURN_AFTER_PLACING_S = (1.0, 2.0)  # the turn key after the cylinder is placed (Sect. 4.1)
RETRY_AFTER_S = 1.0  # stopped this long without the hands coming: the stop missed the spot
RETRY_BACK_S = 0.6  # it then backs up this long and tries again
# How far it pushes the unloaded cylinder, drawn per demonstration: it stops when it sees the
# cylinder this far from where the hand put it, a reaction time late, so the cylinder ends up
# 2-3 cm further: "about 10 centimeters" (Sect. 4.1).
PUSH_MM = (70.0, 110.0)
BACK_AWAY_CLEAR_MM = 65.0  # robot edge to cylinder edge before turning away (the env wants 50)
# Pushing, it sees the cylinder beside or behind the robot: it slid off the nose (towards the
# wall the hand put it beside) and the robot is passing it; it turns to it again and pushes it on
# where it lies.
SLID_OFF_RAD = math.radians(90.0)
REPUSH_AHEAD_RAD = math.radians(60.0)  # it backs up until the cylinder is this close to ahead,
REPUSH_GAP_MM = 20.0  # this far from the robot's edge
REPUSH_BEHIND_MM = 20.0  # and this far ahead along the pile corridor, then turns to it again
REPUSH_EXTRA_MM = 10.0  # having seen it slide off, it pushes it this much further to be sure
REPUSH_AIM_MM = 25.0  # pushing it on, it aims this far off its centre, towards the middle line
# Where the back key would touch a wall this soon, it first turns the robot along the pile
# corridor (then backs on along it).
BACK_WALL_LOOK_S = 0.3
ROBOT_PLUS_CYLINDER_MM = ROBOT_RADIUS_MM + CYLINDER_RADIUS_MM  # centre to centre, touching

Point = tuple[float, float]  # mm
Pose = tuple[float, float, float]  # mm, mm, rad


def command_name(action: Any, max_speed: int) -> str:
    """The command of :data:`COMMANDS` that ``action`` is (ValueError if none)."""
    speeds = native_speeds(action, max_speed)
    for name, fractions in COMMANDS.items():
        if native_speeds(fractions, max_speed) == speeds:
            return name
    raise ValueError(f"action {action!r} ({speeds} native units) is no teacher command")


def _heading_to(pose: Pose, point: Point) -> float:
    return math.atan2(point[1] - pose[1], point[0] - pose[0])


def _ahead_mm(pose: Pose, point: Point, heading: float) -> float:
    """How far ``point`` lies ahead of the robot centre along ``heading`` (mm)."""
    return (point[0] - pose[0]) * math.cos(heading) + (point[1] - pose[1]) * math.sin(heading)


def _stages(seconds: float) -> int:
    return max(1, round(seconds / STAGE_DURATION_S))


@dataclass(frozen=True)
class View:
    """What the teacher sees of the arena at one stage (its perception error included)."""

    pose: Pose  # the robot's, mm and rad
    wheels: tuple[float, float]  # how fast its wheels turn (native units), as its motion shows
    stopped: bool  # the robot stands still
    carrying: bool  # the cylinder is on the robot
    hands: str  # what the teacher's hands are doing: "idle", "waiting", "reaching", "placing"
    unloads: int  # unloadings completed
    cylinders: tuple[Point, ...]  # on the floor, mm
    unloaded: Point | None  # where the cylinder the hand put down stands now, mm


class Path:
    """A polyline the teacher drives along (the corridors' middle line), leg by leg."""

    def __init__(self, points: list[Point]) -> None:
        self.points = [(float(x), float(y)) for x, y in points]
        self.leg = 0  # the robot drives along points[leg] -> points[leg + 1]

    def _distance_to_leg(self, index: int, point: Point) -> float:
        a, b = self.points[index], self.points[index + 1]
        along = _ahead_mm((*a, 0.0), point, _heading_to((*a, 0.0), b))
        t = min(max(along, 0.0), math.dist(a, b))
        heading = _heading_to((*a, 0.0), b)
        nearest = (a[0] + t * math.cos(heading), a[1] + t * math.sin(heading))
        return math.dist(nearest, point)

    def update(self, point: Point) -> None:
        """Move on to the next leg once the robot is nearer to it than to its own."""
        while self.leg < len(self.points) - 2 and self._distance_to_leg(
            self.leg + 1, point
        ) < self._distance_to_leg(self.leg, point):
            self.leg += 1

    def heading(self) -> float:
        """The current leg's direction (rad)."""
        a, b = self.points[self.leg], self.points[self.leg + 1]
        return _heading_to((*a, 0.0), b)

    def to_leg_end(self, point: Point) -> float:
        """How far the current leg's end lies ahead of ``point`` along the leg (mm)."""
        return _ahead_mm((*point, 0.0), self.points[self.leg + 1], self.heading())

    def offset(self, point: Point) -> float:
        """How far ``point`` lies left of the current leg's line (mm; negative: right)."""
        a, heading = self.points[self.leg], self.heading()
        return -(point[0] - a[0]) * math.sin(heading) + (point[1] - a[1]) * math.cos(heading)

    def aim(self, point: Point, lookahead_mm: float) -> Point:
        """The point ``lookahead_mm`` along the path ahead of ``point``'s place on it (past the
        last point the path goes on straight)."""
        a = self.points[self.leg]
        heading = self.heading()
        left = lookahead_mm + max(0.0, _ahead_mm((*a, 0.0), point, heading))
        index = self.leg
        while True:
            a, b = self.points[index], self.points[index + 1]
            length = math.dist(a, b)
            if left <= length or index == len(self.points) - 2:
                heading = _heading_to((*a, 0.0), b)
                return (a[0] + left * math.cos(heading), a[1] + left * math.sin(heading))
            left -= length
            index += 1


class Teacher:
    """The base of the scripted teachers: SB3's ``predict`` around :meth:`_intend`.

    Subclasses write ``_intend()``: the command a person wants now, from ``self.seen`` (what it
    saw a reaction time ago) and ``self.pose`` (where it expects the robot now). The base adds
    the perception, the reaction time and the mistakes (module docstring).
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.base = env.unwrapped
        self.observation_space = getattr(env, "observation_space", None)
        self.action_space = getattr(env, "action_space", None)
        self._world: Any = None  # the episode's world: a new one means a new episode
        self.reset()

    # ------------------------------------------------------------------ the SB3 interface

    def reset(self) -> None:
        """Forget the episode (the next ``predict`` starts a new one)."""
        self._world = None

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` for the teacher's one env; ``observation`` is ``(8,)`` or ``(1, 8)``
        and only its shape is read (the teacher watches the arena, not the robot's sensors).

        ``deterministic=False`` lets the teacher make its occasional mistakes.
        """
        shape = np.shape(observation)
        if shape not in ((8,), (1, 8)):
            raise ValueError(f"a teacher drives one env: observation shape {shape}")
        starting = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        if starting or self._world is None or self._world is not self.base.world:
            self._begin_episode()
        self.views.append(self._look())
        seen_at = max(0, self.stage - self.delay_stages)
        self.seen = self.views[seen_at]
        self.pose, self.wheels = self._expected(
            self.seen.pose, self.seen.wheels, self.commands[seen_at:]
        )
        command = self._next_command(deterministic)
        self.commands.append(command)
        self.stage += 1
        action = np.asarray(COMMANDS[command], dtype=np.float32)
        return (action.reshape(1, 2) if len(shape) == 2 else action), state

    def watch(self, observation: Any, action: Any) -> None:
        """A stage someone else drove (a coached robot): the teacher sees it and follows its
        plan as the robot goes, expecting the robot to answer ``action`` (one of
        :data:`COMMANDS`; otherwise its own key), so a takeover continues from what it saw."""
        self.predict(observation, deterministic=True)
        with contextlib.suppress(ValueError):
            self.command = self.commands[-1] = command_name(action, self.base.max_speed)

    def heading_for_wall(self, seconds: float, margin_mm: float) -> bool:
        """Whether, as it sees the robot (a reaction time late, its keys since included), the
        robot would come within ``margin_mm`` of a wall in ``seconds`` on its present key: a
        person watching sees a crash coming. False before the episode's first stage."""
        if self._world is None or self._world is not self.base.world or not self.commands:
            return False
        return self._would_touch_wall(self.commands[-1], seconds, margin_mm)

    def _would_touch_wall(self, command: str, seconds: float, margin_mm: float = 0.0) -> bool:
        """Whether holding ``command`` for ``seconds`` would bring the robot, as it sees it,
        within ``margin_mm`` of a wall."""
        x, y, _ = self._expected(self.pose, self.wheels, [command] * _stages(seconds))[0]
        return not circle_clear((x, y), ROBOT_RADIUS_MM + margin_mm, self.base.world.layout.walls)

    # ------------------------------------------------------------------ perception and timing

    def _begin_episode(self) -> None:
        self._world = self.base.world
        if self._world is None:
            raise RuntimeError("reset the env before asking the teacher for an action")
        self.rng = np.random.default_rng(int(self.base.np_random.integers(2**63)))
        self.delay_stages = round(float(self.rng.uniform(*REACTION_S)) / STAGE_DURATION_S)
        max_speed = self.base.max_speed
        self.speeds = {name: native_speeds(c, max_speed) for name, c in COMMANDS.items()}
        self.views: list[View] = []
        self.commands: list[str] = []  # the key of every stage so far
        self.stage = 0  # the stage being decided (0: the first)
        self.command = "stop"  # what the robot is doing (the latched key)
        self._mistake_until = -1  # the last stage of a wrong steer
        self.mistakes = 0  # wrong steers so far this episode
        self.path: Path | None = None
        self.arrived = False  # stopped at the spot it drove to (_stop_at)
        self.idle_stages, self.retry_until = 0, -1
        self._task_begin()

    def _look(self) -> View:
        """What the teacher sees now: the arena, each position with its error of judgement."""
        world, rng = self.base.world, self.rng

        def seen(point: Point) -> Point:
            dx, dy = rng.normal(0.0, POSITION_NOISE_MM, 2)
            return (point[0] + float(dx), point[1] + float(dy))

        x, y, heading = world.robot_pose
        pose = (*seen((x, y)), wrap_angle(heading + float(rng.normal(0.0, HEADING_NOISE_RAD))))
        hands = world.hands
        unloaded = None
        if hands.unloads and hands.unload_point is not None:
            near = world.nearest_cylinder(hands.unload_point)
            unloaded = seen(world.cylinder_position(near)) if near is not None else None
        return View(
            pose=pose,
            wheels=(world.drive.left, world.drive.right),
            stopped=world.drive.stopped,
            carrying=world.carrying,
            hands=hands.state,
            unloads=hands.unloads,
            cylinders=tuple(seen(world.cylinder_position(c)) for c in world.floor_cylinders()),
            unloaded=unloaded,
        )

    def _expected(
        self, pose: Pose, wheels: tuple[float, float], commands: list[str]
    ) -> tuple[Pose, tuple[float, float]]:
        """The pose and wheel speeds ``commands`` (one a stage) lead to from ``pose`` and
        ``wheels``, as the robot answers the keys (its wheels speed up and slow down at their
        rate, no slip)."""
        x, y, heading = pose
        drive = DifferentialDrive()
        drive.left, drive.right = wheels
        dt = STAGE_DURATION_S
        for name in commands:
            drive.set_target(*self.speeds[name])
            forward, turn = drive.advance(dt)
            middle = heading + 0.5 * turn * dt
            x, y = x + forward * dt * math.cos(middle), y + forward * dt * math.sin(middle)
            heading += turn * dt
        return (x, y, wrap_angle(heading)), (drive.left, drive.right)

    def _after(self, command: str) -> Pose:
        """Where the robot ends up once it has settled to ``command`` pressed now: how a person
        judges when to let go of a key."""
        return self._expected(self.pose, self.wheels, [command] * SETTLE_STAGES)[0]

    def _next_command(self, deterministic: bool) -> str:
        """The latched command for this stage: the intended one, or a wrong steer now and then."""
        self.cruising = False
        wanted = self._intend()
        if self.stage <= self._mistake_until:
            return self.command
        if not deterministic and self.cruising and self.rng.random() < MISTAKE_RATE:
            self.command = "turn left" if self.rng.random() < 0.5 else "turn right"
            self._mistake_until = self.stage + _stages(self.rng.uniform(*MISTAKE_S)) - 1
            self.mistakes += 1
            return self.command
        if self.command.startswith("spin") and wanted not in (self.command, "stop"):
            wanted = "stop"  # it lets go of a spin key before it presses the next one
        self.command = wanted
        return wanted

    # ------------------------------------------------------------------ shared skills

    def _task_begin(self) -> None:
        """Set up the task's own plan at an episode's start."""

    def _intend(self) -> str:
        raise NotImplementedError

    def _drive(self, speed: str = "forward") -> str:
        """Along ``self.path``: aim ``LOOKAHEAD_MM`` ahead on it, steer when the aim is off."""
        pose, path = self.pose, self.path
        path.update(pose[:2])
        command = self._steer(path.aim(pose[:2], LOOKAHEAD_MM), speed)
        self.cruising = (
            command == "forward"
            and path.to_leg_end(pose[:2]) > CRUISE_CLEAR_MM
            and abs(path.offset(pose[:2])) < CRUISE_OFFSET_MM
        )
        return command

    def _steer(self, aim: Point, speed: str) -> str:
        """The key that points the robot at ``aim``: steer while, letting go now, the robot
        would settle pointing off it (hysteretic); far off, spin."""
        if abs(angle_difference(_heading_to(self.pose, aim), self.pose[2])) > SPIN_ABOVE_RAD:
            return self._spin_towards(_heading_to(self.pose, aim)) or speed
        settled = self._after(speed)
        error = angle_difference(_heading_to(settled, aim), settled[2])  # > 0: aim to the left
        left_band = STEER_OFF_RAD if self.command == "turn left" else STEER_ON_RAD
        right_band = STEER_OFF_RAD if self.command == "turn right" else STEER_ON_RAD
        if error > left_band:
            return "turn left"
        if error < -right_band:
            return "turn right"
        return speed

    def _spin_towards(self, heading: float, clockwise: bool | None = None) -> str | None:
        """Spin until, letting go, the robot would settle within ``SPIN_LET_GO_RAD`` of
        ``heading``; None when there."""
        error = angle_difference(heading, self._after("stop")[2])  # > 0: turn left
        if abs(error) <= SPIN_LET_GO_RAD:
            return None
        if clockwise is None or abs(error) < math.radians(90.0):
            clockwise = error < 0
        return "spin right" if clockwise else "spin left"

    def _stop_at(self, spot: Point, heading: float) -> str:
        """Along the path to ``spot``, slowing down before it, stopping there (it coasts a little
        further). Stopped there while the hands do not come: back up and try again."""
        if self.stage < self.retry_until:
            return "back"
        if self.arrived:
            if self.seen.stopped and self.seen.hands == "idle":
                self.idle_stages += 1
                if self.idle_stages > _stages(RETRY_AFTER_S):
                    self.arrived, self.idle_stages = False, 0
                    self.retry_until = self.stage + _stages(RETRY_BACK_S)
                    return "back"
            return "stop"
        to_go = _ahead_mm(self.pose, spot, heading)
        if to_go <= STOP_COAST_MM:
            self.arrived, self.idle_stages = True, 0
            return "stop"
        return self._drive("slow" if to_go < SLOW_WITHIN_MM else "forward")

    def _repush_aim(self, cylinder: Point) -> Point:
        """Where it steers to push the cylinder on where it lies (by a wall, where it slid):
        ``REPUSH_AIM_MM`` on its corridor-middle side, so the robot keeps off that wall."""
        offset = self.pile.offset(cylinder)  # > 0: left of the middle line
        shift = -math.copysign(min(abs(offset), REPUSH_AIM_MM), offset)
        heading = self.pile.heading() + math.pi / 2  # to the left
        return (cylinder[0] + shift * math.cos(heading), cylinder[1] + shift * math.sin(heading))

    def _passed(self, point: Point, off_rad: float = SLID_OFF_RAD) -> bool:
        """Whether, in the view it has (not the pose it expects now), ``point`` lies more than
        ``off_rad`` off the robot's heading (by default: beside or behind it)."""
        seen = self.seen.pose
        return abs(angle_difference(_heading_to(seen, point), seen[2])) > off_rad

    # Loading (Tasks 1 and 4).
    def _loading_begin(self, after: list[Point]) -> None:
        layout = self.base.layout
        self.path = Path([layout.start_pose[:2], layout.load_spot])
        self.after_loading = after  # the path once turned round
        self.gap_mm = float(self.rng.uniform(*STOP_GAP_MM))
        self.turn_after_stages = _stages(self.rng.uniform(*TURN_AFTER_PLACING_S))
        self.placed_at: int | None = None
        world = self.base.world
        if world.carrying and world.hands.state == "idle":  # taking over after the placing
            self.placed_at = -self.turn_after_stages  # the turn is due: no second wait
        self.turned = False

    def _load(self) -> str | None:
        """Up to the cylinder, stop, wait for the hands, turn round one or two seconds after
        they placed it; None once turned."""
        if self.turned:
            return None
        layout = self.base.layout
        if self.base.world.carrying:  # its own hands placed it: it knows when
            if self.placed_at is None:
                self.placed_at = self.stage
            if self.stage - self.placed_at < self.turn_after_stages:
                return "stop"
            spin = self._spin_towards(layout.load_heading + math.pi, clockwise=False)
            if spin is not None:
                return spin
            self.turned = True
            self.path, self.arrived = Path(self.after_loading), False
            return None
        if self.seen.hands != "idle" or not self.seen.cylinders:
            return "stop"  # the hands are at work
        cylinder = min(self.seen.cylinders, key=lambda c: math.dist(c, layout.load_spot))
        standoff = ROBOT_PLUS_CYLINDER_MM + self.gap_mm
        heading = layout.load_heading
        spot = (
            cylinder[0] - standoff * math.cos(heading),
            cylinder[1] - standoff * math.sin(heading),
        )
        return self._stop_at(spot, heading)

    # Unloading (Tasks 3 and 4): after the hands have put the cylinder down.
    def _unloading_begin(self) -> None:
        layout = self.base.layout
        self.push_mm = float(self.rng.uniform(*PUSH_MM))
        self.pile = Path([layout.unload_spot, layout.route[-1]])  # into the blind pile corridor
        self.unload_step = "face"
        self.slid_off = False  # the cylinder slid off the robot's nose while it pushed

    def _unload(self) -> str | None:
        """Turn to the unloaded cylinder, push it, back away; None once backed away. Should the
        cylinder slide off the robot's nose and the robot pass it, back up behind it, turn to it
        and push it on."""
        cylinder, start = self.seen.unloaded, self.base.world.hands.unload_point
        if cylinder is None:
            return "stop"
        towards = _heading_to(self.pose, cylinder)
        if self.unload_step == "face":
            # the first time a right turn (the hand put it on the right), again the short way
            spin = self._spin_towards(towards, clockwise=None if self.slid_off else True)
            if spin is not None:
                return spin
            self.unload_step, self.path = "push", self.pile
        if self.unload_step == "push":
            extra = REPUSH_EXTRA_MM if self.slid_off else 0.0
            if math.dist(cylinder, start) >= self.push_mm + extra:
                self.unload_step = "back"
            elif self._passed(cylinder):
                self.unload_step, self.slid_off = "behind", True
            elif self.slid_off:
                return self._steer(self._repush_aim(cylinder), "slow")
            else:
                return self._drive("slow")  # straight along the pile corridor
        gap = math.dist(self.pose[:2], cylinder) - ROBOT_PLUS_CYLINDER_MM
        if self.unload_step == "behind":
            behind = (
                _ahead_mm(self.pose, cylinder, self.pile.heading()) >= REPUSH_BEHIND_MM
                and not self._passed(cylinder, REPUSH_AHEAD_RAD)
                and gap >= REPUSH_GAP_MM
            )
            if not behind:
                return self._straighten_to_back() or "back"
            self.unload_step = "face"  # behind it (so not past it): face, then push
            return self._unload()
        if self.unload_step == "back" and gap < BACK_AWAY_CLEAR_MM:
            return self._straighten_to_back() or "back"
        self.unload_step = "done"
        return None

    def _straighten_to_back(self) -> str | None:
        """Where the back key would touch a wall, the spin that first turns the robot along the
        pile corridor; None where backing is clear or the robot is turned so."""
        if not self._would_touch_wall("back", BACK_WALL_LOOK_S):
            return None
        return self._spin_towards(self.pile.heading())


class LoadTeacher(Teacher):
    """Task 1: up the corridor, stop at the cylinder, wait for the hands, turn round one or two
    seconds after they placed it, drive back."""

    def _task_begin(self) -> None:
        layout = self.base.layout
        self._loading_begin([layout.load_spot, layout.route[-1]])

    def _intend(self) -> str:
        return self._load() or self._drive()


class CorridorTeacher(Teacher):
    """Task 2: one lap of the loop along the corridors' middle, taking each corner."""

    def _task_begin(self) -> None:
        layout = self.base.layout
        self.path = Path([layout.start_pose[:2], *layout.route, *layout.route])

    def _intend(self) -> str:
        return self._drive()


class UnloadTeacher(Teacher):
    """Task 3: to the corner, wait for the hands, turn to the cylinder, push it, back away, turn
    away from it."""

    def _task_begin(self) -> None:
        layout = self.base.layout
        self.path = Path([layout.start_pose[:2], layout.unload_spot])
        self._unloading_begin()

    def _intend(self) -> str:
        layout = self.base.layout
        if self.seen.hands != "idle":
            return "stop"
        if self.seen.unloads == 0:
            return self._stop_at(layout.unload_spot, layout.unload_heading)
        after = self._unload()
        if after is not None:
            return after
        away = _heading_to(self.pose, self.seen.unloaded) + math.pi  # for another object
        return self._spin_towards(away, clockwise=True) or "stop"


class DeliveryTeacher(Teacher):
    """Task 4: Task 1's loading, the corridors to the unload corner, Task 3's unloading."""

    def _task_begin(self) -> None:
        layout = self.base.layout
        self._loading_begin([layout.load_spot, *layout.turn_points, layout.unload_spot])
        self._unloading_begin()

    def _intend(self) -> str:
        layout = self.base.layout
        loading = self._load()
        if loading is not None:
            return loading
        if self.seen.hands != "idle":
            return "stop"
        if self.seen.unloads == 0:
            return self._stop_at(layout.unload_spot, layout.unload_heading)
        return self._unload() or "stop"


TEACHERS: dict[str, type[Teacher]] = {
    "load": LoadTeacher,
    "corridor": CorridorTeacher,
    "unload": UnloadTeacher,
    "delivery": DeliveryTeacher,
}


def make_teacher(env: Any) -> Teacher:
    """The scripted teacher of ``env``'s task (a psl-gym Khepera env, possibly wrapped)."""
    layout_name = getattr(env.unwrapped, "layout_name", None)
    if layout_name not in TEACHERS:
        spec = getattr(env, "spec", None)
        raise ValueError(
            f"no scripted teacher for {spec.id if spec else type(env.unwrapped).__name__}: "
            f"teachers exist for the Khepera tasks {sorted(TEACHERS)}"
        )
    max_speed = env.unwrapped.max_speed
    if max_speed > DEFAULT_MAX_SPEED:
        warnings.warn(
            f"the scripted teacher is set for max_speed {DEFAULT_MAX_SPEED} (160 mm/s) or less; "
            f"at {max_speed} it runs into the walls now and then (psl_gym.agents.teachers)",
            stacklevel=2,
        )
    return TEACHERS[layout_name](env)


__all__ = ["COMMANDS", "TEACHERS", "Teacher", "command_name", "make_teacher"]
