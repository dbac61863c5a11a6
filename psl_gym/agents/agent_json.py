"""The file form of a PSL agent's parts, read back with every value checked: its library's
events, ``observations_after``, demonstrations, encoder, env ids and spaces. Shared by the
single-library and the two-layer agents' files; each reader raises ``ValueError`` naming what is
wrong, which the agents' ``load`` turns into a ``FileFormatError``."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from gymnasium import spaces

from psl_gym.agents.encoding import (
    CLOSE,
    NUM_IR_SENSORS,
    ActionEvent,
    Event,
    EventEncoder,
    ObservationEvent,
    started,
)
from psl_gym.envs.khepera import NATIVE_SPEED_LIMIT
from psl_gym.fileio import short_repr
from psl_gym.learners import codec


def check_speeds(events: Iterable[Any], max_speed: int) -> None:
    """``ValueError`` for an action event (checked events: lists or tuples) faster than the
    agent's ``max_speed``: it would be sent clipped while the agent's history kept speeds the
    robot never drove at."""
    for event in events:
        if len(event) == 2 and max(abs(event[0]), abs(event[1])) > max_speed:
            raise ValueError(
                f"action event {list(event)} is faster than the agent's max_speed {max_speed}"
            )


def demonstrations_to_json(sequences: Sequence[Sequence[Event]]) -> dict[str, Any]:
    """The file form of an agent's demonstrations: each distinct event once in ``events``, and
    ``sequences`` of indices into it."""
    table = codec.EventTable()
    rows = [[table(event) for event in sequence] for sequence in sequences]
    return {"events": table.events, "sequences": rows}


def demonstrations_from_json(value: Any) -> list[list[Event]]:
    """:func:`demonstrations_to_json`'s form read back, every event an agent's (None: none)."""
    if value is None:
        return []
    require_object(value, "demonstrations")
    events = value.get("events")
    rows = value.get("sequences")
    if not isinstance(events, list) or not isinstance(rows, list):
        raise ValueError("'demonstrations' must hold lists 'events' and 'sequences'")
    check_agent_events(events, "demonstration")
    decoded = [codec.decode_event(event) for event in events]
    sequences = []
    for row in rows:
        if not isinstance(row, list) or not all(type(index) is int for index in row):
            raise ValueError(f"a demonstration must be a list of event indices: {short_repr(row)}")
        sequences.append(started(codec.index_in(decoded, i, "a demonstration") for i in row))
    return sequences


def observations_after_from_json(rows: Any) -> dict[ActionEvent, set[ObservationEvent]]:
    """``observations_after`` from its file form: ``[[action, [observation, ...]], ...]``."""
    if not isinstance(rows, list):
        raise ValueError("'observations_after' must be a list")
    table: dict[ActionEvent, set[ObservationEvent]] = {}
    for row in rows:
        if not (isinstance(row, list) and len(row) == 2 and isinstance(row[1], list)):
            raise ValueError(
                f"an 'observations_after' row must be [action, [observations]]: {short_repr(row)}"
            )
        action, events = row
        if not _is_int_list(action, 2) or not all(_is_levels(event) for event in events):
            raise ValueError(
                f"observations after {short_repr(action)}: not 8 levels after 2 speeds"
            )
        table[(action[0], action[1])] = {tuple(event) for event in events}
    return table


def library_from_json(library: Any) -> dict[str, Any]:
    """The library payload, if every event in it is an agent's: 8 levels, 2 wheel speeds or
    the episode's start (an empty list)."""
    require_object(library, "library")
    events = library.get("events")
    if isinstance(events, list):
        check_agent_events(events, "library")
    return library


def check_agent_events(events: list[Any], what: str) -> None:
    for event in events:
        if not (event == [] or _is_int_list(event, 2) or _is_levels(event)):
            raise ValueError(
                f"{what} event {short_repr(event)} is no observation or action (8 levels "
                f"0..{CLOSE}, 2 whole speeds within ±{NATIVE_SPEED_LIMIT}, or the start [])"
            )


def _is_levels(value: Any) -> bool:
    """Whether ``value`` is 8 integer levels 0..CLOSE (one pass: save checks every one too)."""
    return (
        isinstance(value, list)
        and len(value) == NUM_IR_SENSORS
        and all(type(level) is int and 0 <= level <= CLOSE for level in value)
    )


def _is_int_list(value: Any, length: int) -> bool:
    """Whether ``value`` is a list of ``length`` integers (bools are no integers here)."""
    return (
        isinstance(value, list)
        and len(value) == length
        and all(type(item) is int and abs(item) <= NATIVE_SPEED_LIMIT for item in value)
    )


def require_object(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"'{name}' must be an object, got {short_repr(value)}")
    return value


def require_string(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"'{name}' must be a string, got {short_repr(value)}")
    return value


def encoder_from_json(data: Any) -> EventEncoder:
    """The encoder of a file; its thresholds must be numbers (``EventEncoder`` checks them)."""
    require_object(data, "encoder")
    for key in ("medium_threshold", "close_threshold", "hysteresis"):
        value = data.get(key, 0.0)
        if type(value) not in (int, float):
            raise ValueError(f"encoder '{key}' must be a number, got {short_repr(value)}")
    return EventEncoder.from_dict(data)


def env_ids_from_json(value: Any) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(env_id, str) for env_id in value):
        raise ValueError(f"'env_ids' must be a list of strings, got {short_repr(value)}")
    return value


def space_to_json(space: spaces.Space | None) -> str | None:
    """An agent file's space: Minari's JSON form, or None."""
    from minari.serialization import serialize_space

    return None if space is None else serialize_space(space)


def space_from_json(text: Any) -> spaces.Space | None:
    """An agent file's space, checked before it is built (a Box may not ask for terabytes);
    ``ValueError`` saying what is wrong."""
    from psl_gym.data.metadata import space_from_json as checked_space

    if text is None:
        return None
    try:
        return checked_space(text)
    except ValueError as exc:
        raise ValueError(f"the space {short_repr(text)} {exc}") from None
