"""The Khepera II infrared proximity sensors: poses, cone of rays and response curve.

Each sensor casts a few rays (one numpy batch per reading, not per physics substep); a ray's
distance maps to a reading through the measured response table, weighted by the ray's angle off
the sensor axis; the sensor reports its strongest ray. Units: mm, rad.
"""

from __future__ import annotations

import math

import numpy as np

from psl_gym.envs.spaces import IR_MAX_READING, NUM_IR_SENSORS

# Sensor poses in the robot frame (x forward, y left, mm; heading deg) [Player driver defaults]:
# 0 left 90, 1 left 45, 2 front-left, 3 front-right, 4 right 45, 5 right 90, 6 rear-right,
# 7 rear-left.
SENSOR_POSES = (
    (10.0, 24.0, 90.0),
    (19.0, 17.0, 45.0),
    (25.0, 6.0, 0.0),
    (25.0, -6.0, 0.0),
    (19.0, -17.0, -45.0),
    (10.0, -24.0, -90.0),
    (-24.0, -10.0, 180.0),
    (-24.0, 10.0, 180.0),
)
# Reading against distance from the sensor to a white surface [RoadNarrows default table]; beyond
# 100 mm we let it fade to nothing at 200 mm (the per-sensor residual dominates out there anyway).
RESPONSE_DISTANCE_MM = np.array([0, 8, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 150, 200], float)
RESPONSE_READING = np.array(
    [1023, 1023, 1000, 450, 275, 190, 150, 125, 110, 100, 90, 80, 30, 0], float
)
RAY_LENGTH_MM = 200.0
# A sensor sees a cone (KiKS casts 7 rays over +-60 deg, Enki 3): we cast 3 rays, the side ones at
# +-25 deg with 0.6 of the axis ray's sensitivity (our assumption of the beam's shape).
RAY_ANGLES_RAD = (-math.radians(25.0), 0.0, math.radians(25.0))
RAY_WEIGHTS = np.array([0.6, 1.0, 0.6])
RESIDUAL_RANGE = (20, 150)  # far readings never reach 0 [pykhepera calibration data]
AMBIENT_DARK = 500  # ambient-light reading in a dim room (command "O")

RAYS_PER_SENSOR = len(RAY_ANGLES_RAD)
_RAY_WEIGHT_TILE = np.tile(RAY_WEIGHTS, NUM_IR_SENSORS)


def _local_rays() -> tuple[np.ndarray, np.ndarray]:
    """Origins (mm) and unit directions of the rays in the robot frame, sensor-major, (8 * 3, 2)."""
    starts, directions = [], []
    for x, y, heading_deg in SENSOR_POSES:
        for offset in RAY_ANGLES_RAD:
            angle = math.radians(heading_deg) + offset
            starts.append((x, y))
            directions.append((math.cos(angle), math.sin(angle)))
    return np.array(starts), np.array(directions)


LOCAL_RAY_STARTS, LOCAL_RAY_DIRECTIONS = _local_rays()
_LX, _LY = LOCAL_RAY_STARTS.T.copy()
_DX, _DY = LOCAL_RAY_DIRECTIONS.T.copy()
_TINY = 1e-300


def response(distance_mm: np.ndarray) -> np.ndarray:
    """The noiseless reading of a sensor facing a white surface at ``distance_mm``."""
    return np.interp(distance_mm, RESPONSE_DISTANCE_MM, RESPONSE_READING)


def ray_distances(
    pose: tuple[float, float, float], boxes: np.ndarray, circles: np.ndarray
) -> np.ndarray:
    """Distance (mm) along every ray to the nearest wall box or circle; RAY_LENGTH_MM if none.

    ``boxes`` is (4, n): rows x_min, y_min, x_max, y_max; ``circles`` is (3, k): rows x, y, radius.
    We cast in numpy (the slab test for the axis-aligned walls) rather than with pymunk's segment
    queries: one query costs ~5 us from Python and a reading needs 24. Element-wise operations on
    (rays, shapes) arrays, few reductions: numpy's per-call overhead dominates at this size.
    """
    x, y, heading = pose
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    ox = (_LX * cos_h - _LY * sin_h + x)[:, None]  # ray origins, world frame, (r, 1)
    oy = (_LX * sin_h + _LY * cos_h + y)[:, None]
    dx = (_DX * cos_h - _DY * sin_h)[:, None]  # unit directions
    dy = (_DX * sin_h + _DY * cos_h)[:, None]
    # 1 / (d + tiny): no division by zero for axis-parallel rays (numpy's errstate costs ~10 us).
    ix, iy = 1.0 / (dx + _TINY), 1.0 / (dy + _TINY)
    tx1, tx2 = (boxes[0] - ox) * ix, (boxes[2] - ox) * ix  # (r, n)
    ty1, ty2 = (boxes[1] - oy) * iy, (boxes[3] - oy) * iy
    enter = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
    leave = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
    hit = (enter <= leave) & (leave >= 0.0)
    distances = np.where(hit, enter, RAY_LENGTH_MM).min(axis=1)
    if circles.shape[1]:
        fx, fy = ox - circles[0], oy - circles[1]  # (r, k)
        b = fx * dx + fy * dy
        disc = b * b - (fx * fx + fy * fy) + circles[2] * circles[2]
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        t = np.where((disc >= 0.0) & (t >= 0.0), t, RAY_LENGTH_MM)
        distances = np.minimum(distances, t.min(axis=1))
    return np.clip(distances, 0.0, RAY_LENGTH_MM)  # 0 if a ray starts inside a wall


def readings(
    distances: np.ndarray, residual: np.ndarray, rng: np.random.Generator, noise: float
) -> np.ndarray:
    """Readings (8,) int from ray distances: cone maximum, residual floor, multiplicative noise.

    ``noise`` is the half-width of a uniform relative error (0.1 = +-10 %).
    """
    weighted = (response(distances) * _RAY_WEIGHT_TILE).reshape(NUM_IR_SENSORS, RAYS_PER_SENSOR)
    clean = np.maximum(weighted.max(axis=1), residual)
    if noise > 0.0:
        clean = clean * rng.uniform(1.0 - noise, 1.0 + noise, NUM_IR_SENSORS)
    return np.clip(np.rint(clean), 0, IR_MAX_READING).astype(np.int64)
