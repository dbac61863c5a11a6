"""The Khepera II's command and sensor units, shared by the simulated and the real robot.

Plain Python and numpy, no gymnasium: the world, the serial protocol and the spaces all build
on these. Sources: ``docs/robot.md``.

>>> native_speeds(np.array([0.5, -1.0], dtype=np.float32), max_speed=20)
(10, -20)
>>> normalized_action((10, -20), max_speed=20)
array([ 0.5, -1. ], dtype=float32)
"""

from __future__ import annotations

import math
import numbers
import reprlib

import numpy as np

IR_MAX_READING = 1023  # 10-bit proximity reading, higher = closer
NUM_IR_SENSORS = 8
SPEED_UNIT_MM_S = 8.0  # one native speed unit = 1 encoder pulse per 10 ms = 8 mm/s
NATIVE_SPEED_LIMIT = 127  # the firmware's range is +-127 units (about 1 m/s)
DEFAULT_MAX_SPEED = 20  # the robot's default speed profile maximum: 20 units = 160 mm/s
STAGE_DURATION_S = 0.1  # one control stage: the paper's 10 Hz
_DTYPE_KINDS = {
    "b": "bools",
    "c": "complex numbers",
    "U": "strings",
    "S": "bytes",
}  # numpy dtype kinds


def check_max_speed(max_speed: int) -> int:
    """Validate ``max_speed`` (native units) and return it as an int."""
    if (
        isinstance(max_speed, bool)
        or not isinstance(max_speed, int | np.integer)
        or not 1 <= max_speed <= NATIVE_SPEED_LIMIT
    ):
        raise ValueError(
            f"max_speed must be an integer from 1 to {NATIVE_SPEED_LIMIT} native units "
            f"(8 mm/s each), got {max_speed!r}"
        )
    return int(max_speed)


def native_speeds(action: object, max_speed: int) -> tuple[int, int]:
    """The integer wheel speeds (native units) the robot executes for ``action``.

    ``action`` is two real numbers (ints or floats: a list, tuple or numpy array) in [-1, 1],
    the action space (a value that float32 rounds into it counts as in it: the space is
    float32). Values outside it, strings, complex numbers, bools, other objects, NaN,
    inf or a wrong shape raise ``ValueError``: a policy sending them has a bug the robot should
    not hide by driving at full speed.
    """
    if isinstance(action, list | tuple) and any(isinstance(v, bool | np.bool_) for v in action):
        # numpy would make (0.5, False) two floats, but keep a bool beside a huge int
        raise ValueError(
            f"action must be two real numbers (ints or floats), got bools: {_shown(action)}"
        )
    try:
        values = np.asarray(action)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"action must be two numbers, got {_shown(action)}") from exc
    if values.dtype.kind == "O":
        values = _real_floats(values, action)
    if values.dtype.kind not in "iuf":
        kind = _DTYPE_KINDS.get(values.dtype.kind, values.dtype.name)
        raise ValueError(
            f"action must be two real numbers (ints or floats), got {kind}: {_shown(action)}"
        )
    if values.shape != (2,):
        raise ValueError(f"action must have shape (2,), got shape {values.shape}: {_shown(action)}")
    # Plain floats from here: this runs every step, and numpy's clip and isfinite on two
    # numbers cost more than the rest of the conversion.
    left, right = float(values[0]), float(values[1])
    if not (math.isfinite(left) and math.isfinite(right)):
        if not np.isfinite(values).all():
            raise ValueError(f"action must be finite, got {_shown(action)}")
        raise _out_of_range(action)  # finite beyond float64's range (a long double)
    if not (-ACTION_LIMIT <= left <= ACTION_LIMIT and -ACTION_LIMIT <= right <= ACTION_LIMIT):
        raise _out_of_range(action)
    return _round_half_away(left, max_speed), _round_half_away(right, max_speed)


# The largest value float32 rounds to 1.0 (half way to the next float32, ties to even): a float64
# computation of 1 may land a hair above it.
ACTION_LIMIT = 1.0 + 2.0**-24


def _out_of_range(action: object) -> ValueError:
    return ValueError(
        f"action must be within [-1, 1] (fractions of max_speed, the action space), got "
        f"{_shown(action)}"
    )


def _real_floats(values: np.ndarray, action: object) -> np.ndarray:
    """An object array of real numbers numpy would not convert (ints beyond 64 bits,
    fractions) as floats, where they are in range (a huge int cannot become a float); anything
    else is refused."""
    elements = [v.item() if isinstance(v, np.generic) else v for v in values.ravel().tolist()]
    if not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in elements):
        raise ValueError(f"action must be two real numbers (ints or floats), got {_shown(action)}")
    if any(v != v or abs(v) == math.inf for v in elements):  # NaN or inf, of any real type
        raise ValueError(f"action must be finite, got {_shown(action)}")
    if any(abs(v) > ACTION_LIMIT for v in elements):  # exact for huge ints and fractions
        raise _out_of_range(action)
    return np.asarray([float(v) for v in elements], dtype=np.float64).reshape(values.shape)


def _shown(action: object) -> str:
    """``action`` for an error message, shortened if long."""
    return reprlib.repr(action)


def _round_half_away(fraction: float, max_speed: int) -> int:
    """``fraction`` (within float32 rounding of [-1, 1], taken as in it) in native units,
    rounded half away from zero."""
    speed = min(1.0, max(-1.0, fraction)) * max_speed
    return int(math.copysign(math.floor(abs(speed) + 0.5), speed))


def normalized_action(speeds: tuple[int, int], max_speed: int) -> np.ndarray:
    """The action in [-1, 1] that :func:`native_speeds` maps back to ``speeds``."""
    # In plain Python (an agent's every stage; numpy's clip costs more than the rest of it).
    # The float64 quotient of two small ints rounds to the same float32 as float32 division.
    left, right = speeds
    return np.array(
        [min(1.0, max(-1.0, left / max_speed)), min(1.0, max(-1.0, right / max_speed))],
        dtype=np.float32,
    )
