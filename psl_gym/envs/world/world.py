"""The simulated arena: a Khepera II, walls, cylinders and the teacher's hands in a pymunk space.

No gymnasium here: the envs, the virtual serial robot and the scripted teachers all drive this.
The pymunk space is in mm, g and s. The robot is a dynamic body whose velocity is set from the
wheel speeds (kinematic drive), so that pymunk resolves its contacts: it stops at walls, slides
along them and pushes cylinders. Physics runs in substeps of <= 10 ms (>= 100 Hz) and <= 2 mm
of travel; a chunk in which nothing is within reach of the robot is one step, which for a free
body is exactly the same motion. Cylinders slide with floor friction (a pivot and a gear joint
to the static body, the usual top-down friction in pymunk).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pymunk

from psl_gym.envs.world import ir
from psl_gym.envs.world.geometry import wrap_angle
from psl_gym.envs.world.hands import HAND_RADIUS_MM, TeacherHands
from psl_gym.envs.world.layouts import CYLINDER_RADIUS_MM, Layout
from psl_gym.envs.world.robot import ROBOT_MASS_G, ROBOT_RADIUS_MM, DifferentialDrive

SUBSTEP_S = 0.01  # physics at >= 100 Hz
# and at most this travel per substep: at the top speed (127 units, ~1 m/s) 10 ms substeps move
# the robot 10 mm, and pushing into a 20 mm wall it went through; at the default max_speed (20,
# 16 mm per 0.1 s) 10 ms substeps move it less, so those runs are unchanged
MAX_SUBSTEP_TRAVEL_MM = 2.0
FREE_MARGIN_MM = 5.0  # extra clearance before a chunk counts as free flight
HANDS_STEP_S = 0.1  # the hands' state machine runs at least this often
CYLINDER_MASS_G = 35.0  # ASSUMPTION: 5 cm wooden block, about 3 cm high
FLOOR_FRICTION = 0.4  # cylinder on the arena floor
GRAVITY_MM_S2 = 9810.0
WALL_FRICTION = 0.2  # the robot slides along walls it touches

ROBOT, WALL, CYLINDER = 1, 2, 3  # pymunk collision types
_CIRCLE_REACH_MM = ir.RAY_LENGTH_MM + 30.0  # robot centre to the farthest point a ray reaches
_NO_CIRCLES = np.zeros((3, 0))
_ROBOT_GROUP = pymunk.ShapeFilter(group=1)


def _contact_begins(arbiter: pymunk.Arbiter, space: pymunk.Space, data: dict) -> None:
    """pymunk callback: count the robot's current contacts and note that one happened."""
    kind = "wall" if arbiter.shapes[1].collision_type == WALL else "cylinder"
    data[kind] += 1
    data["touched_" + kind] = True


def _contact_ends(arbiter: pymunk.Arbiter, space: pymunk.Space, data: dict) -> None:
    kind = "wall" if arbiter.shapes[1].collision_type == WALL else "cylinder"
    data[kind] -= 1


class Cylinder:
    """A wooden cylinder: a sliding body on the floor, or lifted / carried (out of the space)."""

    def __init__(self, position: tuple[float, float], static_body: pymunk.Body) -> None:
        moment = pymunk.moment_for_circle(CYLINDER_MASS_G, 0, CYLINDER_RADIUS_MM)
        self.body = pymunk.Body(CYLINDER_MASS_G, moment)
        self.body.position = position
        self.shape = pymunk.Circle(self.body, CYLINDER_RADIUS_MM)
        self.shape.friction = 0.5
        self.shape.collision_type = CYLINDER
        friction_force = FLOOR_FRICTION * CYLINDER_MASS_G * GRAVITY_MM_S2
        slide = pymunk.PivotJoint(static_body, self.body, (0, 0), (0, 0))
        spin = pymunk.GearJoint(static_body, self.body, 0.0, 1.0)
        for joint, limit in ((slide, friction_force), (spin, friction_force * CYLINDER_RADIUS_MM)):
            joint.max_bias = 0.0  # no position correction: pure friction
            joint.max_force = limit
        self.joints = (slide, spin)
        self.on_floor = True

    def objects(self) -> tuple:
        return (self.body, self.shape, *self.joints)


class World:
    """One episode's arena; see the module docstring. Units: mm, s, rad, native speed units."""

    def __init__(
        self,
        layout: Layout,
        rng: np.random.Generator,
        ir_noise: float = 0.1,
        wheel_noise: float = 0.0,
    ) -> None:
        self.layout = layout
        self.rng = rng
        self.ir_noise = float(ir_noise)
        self.wheel_noise = float(wheel_noise)
        self.time_s = 0.0
        self.drive = DifferentialDrive()
        self.space = pymunk.Space()
        for wall in layout.walls:
            shape = pymunk.Poly(self.space.static_body, wall.corners())
            shape.friction = WALL_FRICTION
            shape.collision_type = WALL
            self.space.add(shape)
        # Rows x_min, x_max, y_min, y_max, shaped (4, 1, walls) for ir.ray_distances.
        boxes = [(w.x_min, w.x_max, w.y_min, w.y_max) for w in layout.walls]
        self._wall_boxes = np.array(boxes, dtype=float).reshape(-1, 4).T[:, None, :].copy()
        x, y, heading = layout.start_pose
        moment = pymunk.moment_for_circle(ROBOT_MASS_G, 0, ROBOT_RADIUS_MM)
        self.body = pymunk.Body(ROBOT_MASS_G, moment)
        self.body.position = (x, y)
        self.body.angle = heading
        robot_shape = pymunk.Circle(self.body, ROBOT_RADIUS_MM)
        robot_shape.friction = WALL_FRICTION
        robot_shape.collision_type = ROBOT
        robot_shape.filter = _ROBOT_GROUP  # so that bounding-box queries skip the robot itself
        self.space.add(self.body, robot_shape)
        # Contacts are counted when they begin and end (a per-substep callback costs too much).
        self._contacts = dict(wall=0, cylinder=0, touched_wall=False, touched_cylinder=False)
        for other in (WALL, CYLINDER):
            self.space.on_collision(
                ROBOT, other, begin=_contact_begins, separate=_contact_ends, data=self._contacts
            )
        self.cylinders = [Cylinder(p, self.space.static_body) for p in layout.cylinders]
        for cylinder in self.cylinders:
            self.space.add(*cylinder.objects())
        self.carried: Cylinder | None = None
        if layout.start_carrying:
            self.carried = Cylinder(layout.start_pose[:2], self.space.static_body)
            self.carried.on_floor = False
            self.cylinders.append(self.carried)
        self.hand_points: list[tuple[float, float]] = []
        self.residual = rng.integers(ir.RESIDUAL_RANGE[0], ir.RESIDUAL_RANGE[1] + 1, 8)
        self.collided = False  # touched a wall during the last advance
        self.pushed = False  # touched a cylinder during the last advance
        self.hands = TeacherHands()

    # --- the robot's interface (what the serial protocol offers) ---

    def set_wheel_speeds(self, left: int, right: int) -> None:
        """Command wheel speeds (native units, clipped to +-127); the actual speeds ramp to them."""
        self.drive.set_target(left, right)

    @property
    def wheel_speeds(self) -> tuple[int, int]:
        return self.drive.speeds

    @property
    def position_counters(self) -> tuple[int, int]:
        """Encoder pulses per wheel (0.08 mm each)."""
        return int(self.drive.left_pulses), int(self.drive.right_pulses)

    def set_position_counters(self, left: int, right: int) -> None:
        self.drive.left_pulses, self.drive.right_pulses = float(left), float(right)

    def read_proximity(self) -> np.ndarray:
        """The 8 IR proximity readings (int 0..1023, higher = closer), noisy."""
        return ir.readings(self._ray_distances(), self.residual, self.rng, self.ir_noise)

    def ideal_proximity(self) -> np.ndarray:
        """The readings without noise (draws no random numbers): for rendering and tests."""
        return ir.readings(self._ray_distances(), self.residual, self.rng, 0.0)

    def _ray_distances(self) -> np.ndarray:
        """Every IR ray's distance (mm) to the walls, the floor cylinders and the hands."""
        pose = self.robot_pose
        circles = [(*self.cylinder_position(c), CYLINDER_RADIUS_MM) for c in self.floor_cylinders()]
        circles += [(x, y, HAND_RADIUS_MM) for x, y in self.hand_points]
        # Only circles within reach of some ray (most steps: none, and numpy work is saved).
        circles = [c for c in circles if math.dist(c[:2], pose[:2]) < _CIRCLE_REACH_MM + c[2]]
        circles = np.array(circles, dtype=float).T if circles else _NO_CIRCLES
        return ir.ray_distances(pose, self._wall_boxes, circles)

    def read_ambient(self) -> np.ndarray:
        """The 8 ambient-light readings: a dim room, ~500 everywhere (a simple model on purpose)."""
        noise = self.rng.uniform(-self.ir_noise, self.ir_noise, 8) if self.ir_noise else 0.0
        return np.rint(ir.AMBIENT_DARK * (1.0 + noise)).astype(np.int64)

    # --- time ---

    def advance(self, dt_s: float) -> None:
        """Run physics (substeps of <= 10 ms) and the teacher's hands for ``dt_s`` seconds."""
        if not dt_s >= 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be a finite time >= 0 s, got {dt_s!r}")
        contacts = self._contacts
        contacts["touched_wall"] = contacts["wall"] > 0
        contacts["touched_cylinder"] = contacts["cylinder"] > 0
        remaining = dt_s
        while remaining > 1e-12:
            chunk = min(remaining, HANDS_STEP_S)
            self._physics(chunk)
            self.hands.update(self, chunk)
            remaining -= chunk
        self.collided = contacts["touched_wall"]
        self.pushed = contacts["touched_cylinder"]

    def _physics(self, dt_s: float) -> None:
        if self.wheel_noise > 0.0:  # a new slip per chunk (<= 0.1 s)
            # a wheel that slips loses ground speed down to a standstill, it never turns back
            slip = np.maximum(0.0, 1.0 + self.wheel_noise * self.rng.standard_normal(2))
            self.drive.set_slip(*slip.tolist())
        forward, turn = self.drive.advance(dt_s)  # mean motion over the chunk
        substeps = max(
            1,
            math.ceil(dt_s / SUBSTEP_S - 1e-9),
            math.ceil(abs(forward) * dt_s / MAX_SUBSTEP_TRAVEL_MM - 1e-9),
        )
        sub_dt = dt_s / substeps  # <= 10 ms, and <= 2 mm of travel
        body, step, contacts = self.body, self.space.step, self._contacts
        # Aim the body once per chunk along the chord of the arc the wheels drive: the free body
        # then ends the chunk exactly where the arc does (substeps lie within 1 mm of the arc),
        # with no Python work per substep. A wall contact only removes the velocity into the
        # wall, as re-aiming would; pushing a cylinder we re-aim every substep, as the motors
        # hold the wheel speeds against it.
        half_turn = 0.5 * turn * dt_s
        chord = forward * (math.sin(half_turn) / half_turn if half_turn else 1.0)
        direction = body.angle + half_turn
        body.velocity = (chord * math.cos(direction), chord * math.sin(direction))
        body.angular_velocity = turn
        if self._free_flight(abs(chord) * dt_s):
            # Nothing within reach: one step gives exactly what the substeps would (a free body
            # moves linearly) without their Python overhead. Contacts always get the substeps.
            step(dt_s)
        else:
            for _ in range(substeps):
                if contacts["cylinder"]:
                    angle = body.angle
                    body.velocity = (forward * math.cos(angle), forward * math.sin(angle))
                    body.angular_velocity = turn
                step(sub_dt)
        self.time_s += dt_s

    def _free_flight(self, travel_mm: float) -> bool:
        """Whether no contact can happen while the robot moves ``travel_mm``: no contact now, no
        cylinder sliding, no shape's bounding box within reach of the robot's."""
        contacts = self._contacts
        if contacts["wall"] or contacts["cylinder"]:
            return False
        for cylinder in self.cylinders:
            if cylinder.on_floor and cylinder.body.velocity.length > 0.01:  # mm/s
                return False
        x, y = self.body.position
        reach = ROBOT_RADIUS_MM + travel_mm + FREE_MARGIN_MM
        return not self.space.bb_query(
            pymunk.BB(x - reach, y - reach, x + reach, y + reach), _ROBOT_GROUP
        )

    # --- privileged state (for tasks, teachers, rendering) ---

    @property
    def robot_pose(self) -> tuple[float, float, float]:
        """(x_mm, y_mm, heading_rad in [-pi, pi))."""
        x, y = self.body.position
        heading = wrap_angle(self.body.angle)
        return (x, y, heading)

    @property
    def carrying(self) -> bool:
        return self.carried is not None

    def floor_cylinders(self) -> list[Cylinder]:
        return [c for c in self.cylinders if c.on_floor]

    def cylinder_position(self, cylinder: Cylinder) -> tuple[float, float]:
        if cylinder is self.carried:
            return self.robot_pose[:2]
        x, y = cylinder.body.position
        return (x, y)

    def nearest_cylinder(
        self, point: tuple[float, float], skip: Sequence[Cylinder] = ()
    ) -> Cylinder | None:
        """The floor cylinder nearest to ``point``, other than those in ``skip``, or None."""
        floor = [c for c in self.floor_cylinders() if c not in skip]
        return min(floor, key=lambda c: math.dist(self.cylinder_position(c), point), default=None)

    # --- what the teacher's hands do ---

    def show_hands(self, points: list[tuple[float, float]]) -> None:
        """Put the hands at ``points``: the IR sees them; they push nothing (not in the space)."""
        self.hand_points = list(points)

    def lift_cylinder(self, cylinder: Cylinder) -> None:
        """Take a cylinder off the floor (the IR no longer sees it)."""
        self.space.remove(*cylinder.objects())
        cylinder.on_floor = False

    def place_on_robot(self) -> None:
        """Put the lifted cylinder on the robot, which carries it from now on."""
        self.carried = next(c for c in self.cylinders if not c.on_floor)

    def put_down_cylinder(self, point: tuple[float, float]) -> None:
        """Take the carried cylinder off the robot and stand it on the floor at ``point``."""
        cylinder = self.carried
        self.carried = None
        cylinder.body.position = point
        cylinder.body.velocity = (0.0, 0.0)
        cylinder.body.angular_velocity = 0.0
        cylinder.on_floor = True
        self.space.add(*cylinder.objects())
