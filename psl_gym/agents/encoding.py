"""Events for PSL: thresholded IR observations and native wheel-speed actions (docs/psl.md).

The paper's only design bias is thresholding each of the 8 proximity readings into far, medium
or close; an action is the pair of integer wheel speeds actually sent to the robot. Both kinds of
event are tuples of ints (so a PSL library stays a plain JSON file) and they never collide: an
observation event has 8 elements, an action event 2.

A Minari episode holds observations ``o_0..o_T`` (``o_0`` from ``reset``) and actions
``a_0..a_{T-1}`` (``a_k`` taken after seeing ``o_k``). Its event sequence is

    η = (y_0, u_1, y_1, u_2, y_2, ..., u_T, y_T)   with y_k = obs(o_k), u_{k+1} = act(a_k),

so at stage k the agent predicts the action u_k from a history that ends with the observation
y_{k-1}, as in the paper's Sect. 4 (its first stage is predicted from the reset observation).

Hysteresis (``hysteresis``, a relative margin; 0 turns it off): a sensor's level changes only
when its reading crosses a threshold by the margin, a Schmitt trigger per sensor. A reading near
a threshold (a side wall, a stationary hand) then keeps one level instead of flickering with the
noise, which would break PSL's long matches exactly where it must time a pause. It needs the
previous observation's levels: an episode is encoded in order, the agent keeps its last levels.
The default margin, 0.1, is about the IR noise (+-10 %); ``hysteresis=0`` gives the plain
thresholds. Its measurements: ``docs/experiments.md``.

>>> encoder = EventEncoder(hysteresis=0)
>>> encoder.observation_event([0, 150, 199, 200, 499, 500, 1023, 30])
(0, 0, 0, 1, 1, 2, 2, 0)
>>> encoder.episode_events([[0] * 8, [600] * 8], [[0.5, -0.5]], max_speed=20)
[(0, 0, 0, 0, 0, 0, 0, 0), (10, -10), (2, 2, 2, 2, 2, 2, 2, 2)]
>>> is_action_event((10, -10)), is_action_event((0,) * 8)
(True, False)
>>> schmitt = EventEncoder(hysteresis=0.15)  # medium: up from 230, down below 170
>>> [schmitt.observation_event([210] * 8, previous=(level,) * 8)[0] for level in (FAR, MEDIUM)]
[0, 1]
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from psl_gym.envs.khepera import IR_MAX_READING, NUM_IR_SENSORS, native_speeds

FAR, MEDIUM, CLOSE = 0, 1, 2

# Defaults from the IR response to a white surface (docs/robot.md): 275 at 30 mm, 190 at 40 mm,
# 1000 at 10 mm, 450 at 20 mm. "Medium" from 200 (about 38 mm) keeps the far residual of
# 20-150 (plus 10 % noise) reliably "far"; "close" from 500 (about 19 mm) is a wall or
# cylinder within two centimetres: the paper's "distances of a few centimeters".
DEFAULT_MEDIUM_THRESHOLD = 200.0  # raw IR reading, inclusive
DEFAULT_CLOSE_THRESHOLD = 500.0  # raw IR reading, inclusive
DEFAULT_HYSTERESIS = 0.1  # relative margin around each threshold (module docstring)

ObservationEvent = tuple[int, ...]  # 8 levels in {FAR, MEDIUM, CLOSE}
ActionEvent = tuple[int, int]  # (left, right) native speed units (8 mm/s each)
Event = ObservationEvent | ActionEvent
EPISODE_START: Event = ()  # the first event of every sequence a PSL library learns or acts on


def is_action_event(event: object) -> bool:
    """Whether ``event`` is an action event (a pair of wheel speeds)."""
    return isinstance(event, tuple) and len(event) == 2


def started(sequence: Iterable[Event]) -> list[Event]:
    """``sequence`` from the episode's start: ``EPISODE_START`` first (added where missing)."""
    events = list(sequence)
    return events if events[:1] == [EPISODE_START] else [EPISODE_START, *events]


def action_event(speeds: Sequence[int]) -> ActionEvent:
    """The action event of native wheel speeds ``(left, right)``."""
    left, right = speeds
    return int(left), int(right)


@dataclass(frozen=True)
class EventEncoder:
    """Turns raw IR readings into observation events; its thresholds belong to the agent."""

    medium_threshold: float = DEFAULT_MEDIUM_THRESHOLD
    close_threshold: float = DEFAULT_CLOSE_THRESHOLD
    hysteresis: float = DEFAULT_HYSTERESIS

    def __post_init__(self) -> None:
        if not 0 < self.medium_threshold < self.close_threshold <= IR_MAX_READING:
            raise ValueError(
                f"IR thresholds must satisfy 0 < medium < close <= {IR_MAX_READING}, got "
                f"medium={self.medium_threshold!r}, close={self.close_threshold!r}"
            )
        margin = self.hysteresis
        if not (
            0 <= margin < 1
            and self.medium_threshold * (1 + margin) < self.close_threshold * (1 - margin)
        ):
            raise ValueError(
                f"hysteresis must be in [0, 1) and keep the medium band below the close band, "
                f"got {margin!r} with thresholds {self.medium_threshold!r}, "
                f"{self.close_threshold!r}"
            )

    def _readings(self, observations: Any) -> np.ndarray:
        readings = np.asarray(observations, dtype=np.float64)
        if readings.ndim == 0 or readings.shape[-1] != NUM_IR_SENSORS:
            raise ValueError(
                f"an observation must have {NUM_IR_SENSORS} IR readings, got shape {readings.shape}"
            )
        if not np.all(np.isfinite(readings)):
            raise ValueError(f"IR readings must be finite, got {observations!r}")
        return readings

    def _levels(self, readings: np.ndarray, scale: float) -> np.ndarray:
        levels = (readings >= self.medium_threshold * scale).astype(np.int64)
        return levels + (readings >= self.close_threshold * scale)

    def observation_levels(self, observations: Any, previous: Any = None) -> np.ndarray:
        """Levels (0 far, 1 medium, 2 close) of readings shaped ``(..., 8)``.

        ``previous``: the levels before these readings (hysteresis only); None: the plain
        thresholds, as for the first observation of an episode.
        """
        readings = self._readings(observations)
        if previous is None or not self.hysteresis:
            return self._levels(readings, 1.0)
        # A level rises only past a raised threshold and falls only below a lowered one.
        rise_to = self._levels(readings, 1.0 + self.hysteresis)
        fall_to = self._levels(readings, 1.0 - self.hysteresis)
        return np.clip(np.asarray(previous, dtype=np.int64), rise_to, fall_to)

    def sequence_levels(self, observations: Any) -> np.ndarray:
        """Levels ``(T, 8)`` of one episode's readings ``(T, 8)``, encoded in order."""
        readings = self._readings(observations)
        if readings.ndim != 2:
            raise ValueError(f"expected a sequence of observations, got shape {readings.shape}")
        if not self.hysteresis:
            return self._levels(readings, 1.0)
        rise_to = self._levels(readings, 1.0 + self.hysteresis)
        fall_to = self._levels(readings, 1.0 - self.hysteresis)
        levels = self._levels(readings, 1.0)
        for index in range(1, len(levels)):
            levels[index] = np.clip(levels[index - 1], rise_to[index], fall_to[index])
        return levels

    def observation_event(self, observation: Any, previous: Any = None) -> ObservationEvent:
        """The event of one observation (8 raw readings); ``previous``: the last event's levels
        (for hysteresis)."""
        # observation_levels in plain Python: numpy's per-call cost outweighs 8 readings, and
        # this runs at every stage; the same float comparisons give the same levels.
        readings = np.asarray(observation, dtype=np.float64)
        if readings.shape != (NUM_IR_SENSORS,):
            self._readings(readings)  # names a wrong number of readings
            raise ValueError(f"expected one observation, got shape {readings.shape}")
        values = readings.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"IR readings must be finite, got {observation!r}")
        medium, close = self.medium_threshold, self.close_threshold
        if previous is None or not self.hysteresis:
            return tuple([(r >= medium) + (r >= close) for r in values])
        before = [int(level) for level in previous]
        if len(before) != NUM_IR_SENSORS:
            raise ValueError(f"expected {NUM_IR_SENSORS} previous levels, got {previous!r}")
        rise, fall = 1.0 + self.hysteresis, 1.0 - self.hysteresis
        medium_up, close_up = medium * rise, close * rise
        medium_down, close_down = medium * fall, close * fall
        # np.clip(before, rise_to, fall_to): a level rises only past a raised threshold and
        # falls only below a lowered one
        levels = []
        for level, r in zip(before, values, strict=True):
            rise_to = (r >= medium_up) + (r >= close_up)
            fall_to = (r >= medium_down) + (r >= close_down)
            levels.append(min(max(level, rise_to), fall_to))
        return tuple(levels)

    def episode_events(self, observations: Any, actions: Any, max_speed: int) -> list[Event]:
        """The event sequence ``(y_0, u_1, y_1, ..., u_T, y_T)`` of one episode (module doc).

        ``actions`` are the env's normalized actions; ``max_speed`` the env's, to recover the
        native speeds it sent.
        """
        levels = self.sequence_levels(observations)
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, 2)
        if levels.ndim != 2 or len(levels) != len(actions) + 1:
            raise ValueError(
                f"an episode needs one more observation than actions, got {levels.shape[0]} "
                f"observations and {len(actions)} actions"
            )
        events: list[Event] = [tuple(int(v) for v in levels[0])]
        for action, level_row in zip(actions, levels[1:], strict=True):
            events.append(action_event(native_speeds(action, max_speed)))
            events.append(tuple(int(v) for v in level_row))
        return events

    def to_dict(self) -> dict[str, float]:
        return {
            "medium_threshold": self.medium_threshold,
            "close_threshold": self.close_threshold,
            "hysteresis": self.hysteresis,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EventEncoder:
        """The encoder of :meth:`to_dict`; files from before hysteresis existed had none."""
        return cls(
            float(data["medium_threshold"]),
            float(data["close_threshold"]),
            float(data.get("hysteresis", 0.0)),
        )
