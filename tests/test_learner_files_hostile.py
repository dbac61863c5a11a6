"""Small hostile learner files: loading stays about linear in the file's size, or refuses.

Work is counted, not timed: the lines of ``psl_gym.learners`` a load runs (``sys.settrace``),
which grow with the file's size, not with its square.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import psl_gym.learners
from psl_gym.errors import FileFormatError
from psl_gym.learners import PSL, SLearning, load_learner
from psl_gym.learners import psl as psl_module
from psl_gym.learners.codec import save_payload

LEARNERS_FOLDER = str(Path(psl_gym.learners.__file__).parent)


def work(call: Callable[[], Any]) -> tuple[Any, int]:
    """``call()``'s result (or exception) and the lines of ``psl_gym.learners`` it ran."""
    lines = 0

    def local(frame, event, arg):
        nonlocal lines
        if event == "line":
            lines += 1
        return local

    def tracer(frame, event, arg):
        return local if frame.f_code.co_filename.startswith(LEARNERS_FOLDER) else None

    previous = sys.gettrace()
    sys.settrace(tracer)
    try:
        result = call()
    except Exception as exc:  # noqa: BLE001 - returned for the test to check
        result = exc
    finally:
        sys.settrace(previous)
    return result, lines


def loading(tmp_path: Path, payload: dict) -> Callable[[], Any]:
    path = tmp_path / "hostile.json"
    save_payload(path, payload)
    return lambda: load_learner(path)


# -- S-Learning: a chain of patterns ----------------------------------------------------------


def slearning_chain(n: int) -> dict:
    """``n`` patterns, each the child of the one before, and a ``max_length`` that allows it."""
    return {
        "learner": "SLearning",
        "max_length": 10**9,
        "clock": n,
        "events": ["A", "B"],
        "patterns": [[i, i % 2, 1 + i % 3, i] for i in range(n)],
    }


def test_a_chain_of_patterns_loads_in_linear_work(tmp_path):
    small, small_work = work(loading(tmp_path, slearning_chain(500)))
    large, large_work = work(loading(tmp_path, slearning_chain(1000)))
    assert isinstance(large, SLearning) and len(large) == 1000
    assert large_work < 2.5 * small_work  # quadratic work would be four times as much
    chain = [large._root]
    while chain[-1].children:
        chain.extend(chain[-1].children.values())
    best = (0, 0)  # each pattern's best is the highest (N, seen) below it, as learning leaves it
    for node in reversed(chain):
        assert node.best == best
        best = max(best, (node.count, node.seen))
    assert large.to_dict() == slearning_chain(1000)


# -- PSL: many heads on one body ----------------------------------------------------------------


def psl_heads(n: int) -> dict:
    return {
        "learner": "PSL",
        "max_length": None,
        "confidence_update": "authors",
        "clock": 0,
        "events": list(range(n)),
        "nodes": [[0, 0]],
        "hypotheses": [[1, i, 1, 0, 0] for i in range(n)],
    }


def test_many_heads_on_one_body_load_in_linear_work(tmp_path):
    small, small_work = work(loading(tmp_path, psl_heads(1000)))
    large, large_work = work(loading(tmp_path, psl_heads(2000)))
    assert isinstance(large, PSL) and len(large) == 2000
    assert large_work < 2.5 * small_work  # comparing each head with the others: four times
    assert large.to_dict()["hypotheses"] == psl_heads(2000)["hypotheses"]


@pytest.mark.parametrize("repeat", [0, 1.0, True])  # equal events: 1 == 1.0 == True
def test_a_repeated_head_is_still_refused(tmp_path, repeat):
    payload = psl_heads(3)
    payload["events"].append(repeat)  # another entry of the table, an event equal to a head
    payload["hypotheses"].append([1, 3, 1, 0, 0])
    with pytest.raises(FileFormatError, match="hypothesis 3 repeats the head"):
        loading(tmp_path, payload)()


# -- PSL matching: a stream that replays a sequence again and again --------------------------


def psl_stream(length: int, repeats: int, depth: int, **extra: Any) -> dict:
    """One sequence of ``length`` A's, learned ``repeats`` times, over a chain ``depth`` deep."""
    return {
        "learner": "PSL",
        "max_length": None,
        "confidence_update": "matching",
        "clock": 0,
        "events": ["A"],
        "nodes": [[i, 0] for i in range(depth)],
        "hypotheses": [[depth, 0, 1, 0, 0]],
        "sequences": [[0] * length],
        "stream": [0] * repeats,
        **extra,
    }


def test_a_stream_replaying_too_much_is_refused_before_recording_it(tmp_path):
    # 1 000 events over a chain 10 deep record 9 955 occurrences a call
    repeats = psl_module.MAX_REPLAYED_PLACES // 9000
    refused, lines = work(loading(tmp_path, psl_stream(1000, repeats, 10)))
    assert isinstance(refused, FileFormatError)
    assert "replays more than 16777216 body occurrences (MAX_REPLAYED_PLACES)" in str(refused)
    assert lines < 30 * (repeats + 1000 * 10)  # reading the stream, counting one call


def test_a_deep_replay_is_refused_within_the_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(psl_module, "MAX_REPLAYED_PLACES", 5000)
    refused, lines = work(loading(tmp_path, psl_stream(2000, 1, 1000)))  # ~1.5 million
    assert isinstance(refused, FileFormatError) and "MAX_REPLAYED_PLACES" in str(refused)
    assert lines < 30 * (5000 + 2000 + 1000)  # the limit, not the replay, bounds the count


def recorded(psl: PSL) -> int:
    """The body occurrences a matching library holds."""
    total = sum(len(places) for places in psl._places_after.values())
    stack = [psl._root]
    while stack:
        node = stack.pop()
        total += len(node.places or ())
        stack.extend((node.children or {}).values())
    return total


def test_the_limit_counts_exactly_what_a_load_records(monkeypatch):
    psl = PSL(confidence_update="matching")
    psl.train_until(["ABCABD", "ABDABC"], target_accuracy=1.0)
    psl.learn("DCABDCAB", start=5)
    payload = psl.to_dict()
    places = recorded(PSL.from_dict(payload))
    assert places == recorded(psl)
    monkeypatch.setattr(psl_module, "MAX_REPLAYED_PLACES", places)
    assert PSL.from_dict(payload).to_dict() == payload
    monkeypatch.setattr(psl_module, "MAX_REPLAYED_PLACES", places - 1)
    with pytest.raises(ValueError, match="replays more than"):
        PSL.from_dict(payload)


@pytest.mark.parametrize(
    ("starts", "problem"),
    [
        ({"a": 1}, "'starts' must be a list"),
        ([1], "'starts' has 1 entries for 2 in 'stream'"),
        ([1, 0], "start 0 is outside 1..4"),
        ([1, 5], "start 5 is outside 1..4"),
        ([1, True], "'starts' must hold whole numbers"),
        ([1, 2.0], "'starts' must hold whole numbers"),
        ([1, 2**80], "start 1208925819614629174706176 is outside"),
    ],
)
def test_bad_starts_are_refused(tmp_path, starts, problem):
    with pytest.raises(FileFormatError, match="malformed PSL learner: " + problem[:30]):
        loading(tmp_path, psl_stream(4, 2, 2, starts=starts))()
