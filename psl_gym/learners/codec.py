"""Learner files: events as JSON values, and the one file kind all learners share.

A learner file is written by :func:`psl_gym.fileio.write_json_atomic` (atomic, never pickle) as
``{"format": "psl-gym-learner", "version": 1, "learner": NAME, ...}`` where ``NAME`` is
``"PSL"``, ``"SLearning"`` or ``"FirstOrderMarkov"`` and the rest is that learner's
``to_dict()`` (documented in its class). Events are stored once, in a table ``"events"``, and
referred to by their index in it. An event is stored as JSON: ``null``, ``true``/``false``,
an integer (of at most 63 digits), a finite float, a string, or a list standing for a tuple
(nested at most ``MAX_EVENT_DEPTH`` deep, so that the file can be read back); a list can only
mean a tuple because a list is not hashable and so is never an event.

>>> encode_event((10, -10)), decode_event([0, 1, [2, "a"]])
([10, -10], (0, 1, (2, 'a')))
>>> encode_event(frozenset())  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: event frozenset() cannot be stored in a file: frozenset is not one of None, ...
"""

from __future__ import annotations

import math
import os
from collections.abc import Hashable
from typing import Any

from psl_gym.errors import FileFormatError
from psl_gym.fileio import (
    MAX_JSON_DEPTH,
    MAX_NUMBER_CHARS,
    read_json,
    short_repr,
    write_json_atomic,
)

FILE_FORMAT = "psl-gym-learner"
FILE_VERSION = 1
JSON = Any
MAX_INT = 2**62  # for counts, stamps, clocks: PSL keeps them in 64-bit arrays, with room to grow
# Events a file can hold and still be read (fileio's limits): integers of a sign and at most 63
# digits; tuples nested so deep that an agent file (library inside agent) stays within the depth.
MAX_EVENT_INT = 10 ** (MAX_NUMBER_CHARS - 1)
MAX_EVENT_DEPTH = MAX_JSON_DEPTH - 8


def encode_event(event: Hashable, _whole: Hashable = None, _depth: int = 0) -> JSON:
    """The JSON value of an event; ``ValueError`` naming it when it cannot be stored, or could
    be but not read back (:func:`psl_gym.fileio.parse_json`'s limits)."""
    whole = event if _whole is None else _whole
    if isinstance(event, int) and not -MAX_EVENT_INT < event < MAX_EVENT_INT:
        raise ValueError(
            f"event {short_repr(whole)} cannot be stored in a file: an integer of more than "
            f"{MAX_NUMBER_CHARS - 1} digits"
        )
    if event is None or isinstance(event, (bool, int, str)):
        return event
    if isinstance(event, float):
        if not math.isfinite(event):
            raise ValueError(f"event {whole!r} cannot be stored in a file: {event} is not finite")
        return event
    if isinstance(event, tuple):
        if _depth >= MAX_EVENT_DEPTH:
            raise ValueError(
                f"event {short_repr(whole)} cannot be stored in a file: tuples nested more "
                f"than {MAX_EVENT_DEPTH} deep"
            )
        return [encode_event(item, whole, _depth + 1) for item in event]
    raise ValueError(
        f"event {whole!r} cannot be stored in a file: {type(event).__name__} is not one of "
        "None, bool, int, float, str, tuple (nested)"
    )


def decode_event(value: JSON) -> Hashable:
    """The event a JSON value stands for; ``ValueError`` for a value that is no event."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"event value {value!r} is not finite")
        return value
    if isinstance(value, list):
        return tuple(decode_event(item) for item in value)
    raise ValueError(
        f"{short_repr(value)} is not an event (expected null, bool, number, string or list)"
    )


class EventTable:
    """Gives each distinct event an index, for writing a file."""

    def __init__(self) -> None:
        self.index: dict[Hashable, int] = {}
        self.events: list[JSON] = []

    def __call__(self, event: Hashable) -> int:
        position = self.index.get(event)
        if position is None:
            position = self.index[event] = len(self.events)
            self.events.append(encode_event(event))
        return position


def decode_event_table(payload: dict[str, Any]) -> list[Hashable]:
    """The ``"events"`` table of a payload, decoded; equal events become one shared object."""
    values = require(payload.get("events"), list, "'events' must be a list")
    return [decode_event(value) for value in values]


def require(value: Any, kind: type | tuple[type, ...], problem: str) -> Any:
    """``value`` if it is of ``kind`` (bools are not ints here), else ``ValueError(problem)``."""
    if not isinstance(value, kind) or (isinstance(value, bool) and bool not in _as_tuple(kind)):
        raise ValueError(problem)
    return value


def require_int_rows(rows: Any, width: int, name: str) -> list[list[int]]:
    """A list of rows of ``width`` integers (each of magnitude below ``MAX_INT``), else
    ``ValueError`` naming the bad row."""
    require(rows, list, f"'{name}' must be a list")
    for number, row in enumerate(rows):
        if (
            not isinstance(row, list)
            or len(row) != width
            or not all(
                isinstance(x, int) and not isinstance(x, bool) and -MAX_INT < x < MAX_INT
                for x in row
            )
        ):
            raise ValueError(f"'{name}' row {number} must be a list of {width} integers: {row!r}")
    return rows


def require_clock(payload: dict[str, Any]) -> int:
    """The payload's ``clock``: an integer 0 <= clock < ``MAX_INT``, else ``ValueError``."""
    clock = require(payload.get("clock"), int, "'clock' must be an integer")
    if not 0 <= clock < MAX_INT:
        raise ValueError(f"'clock' must be from 0 to 2**62 - 1, got {clock}")
    return clock


def index_in(table: list, position: int, what: str) -> Any:
    if not 0 <= position < len(table):
        raise ValueError(f"{what} refers to index {position}, outside 0..{len(table) - 1}")
    return table[position]


def _as_tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def save_payload(path: str | os.PathLike, payload: dict[str, Any]) -> None:
    """Write a learner's ``to_dict()`` as a learner file (compressed when ``path`` ends .gz)."""
    write_json_atomic(path, payload, file_format=FILE_FORMAT, version=FILE_VERSION)


def load_payload(path: str | os.PathLike) -> dict[str, Any]:
    """Read a learner file; ``FileFormatError`` naming the file for anything wrong."""
    return read_json(path, file_format=FILE_FORMAT, versions={FILE_VERSION})


def from_file(path: str | os.PathLike, classes: dict[str, type]) -> Any:
    """The learner in ``path``, of one of ``classes`` (name -> class)."""
    document = load_payload(path)
    name = document.get("learner")
    if not isinstance(name, str) or name not in classes:
        raise FileFormatError(
            path, f"holds learner {name!r}, expected one of {', '.join(sorted(classes))}"
        )
    try:
        return classes[name].from_dict(document)
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:
        raise FileFormatError(path, f"malformed {name} learner: {exc}") from None
