"""Learner files: round trips, every event kind the project uses, and every way a file is bad."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.errors import FileFormatError
from psl_gym.fileio import write_json_atomic
from psl_gym.learners import PSL, FirstOrderMarkov, SLearning, learner_from_dict, load_learner
from psl_gym.learners.codec import FILE_FORMAT

ROBOT_EVENTS = [(10, -10), (0, 1, 2, 0, 0, 0, 0, 0), (10, 10), (0, 1, 2, 0, 0, 0, 0, 0)] * 5
ODD_EVENTS = [None, True, 3, -2.5, "x", ((1, ("a", None)), 0.25), (), None, True, 3, "x"] * 3
LEARNERS = [PSL, lambda: PSL(max_length=2, confidence_update="matching"), SLearning,
            FirstOrderMarkov]  # fmt: skip


def predictions(learner, stream) -> list:
    return [learner.predict(stream[:end]) for end in range(len(stream) + 1)]


@pytest.mark.parametrize("make", LEARNERS)
@pytest.mark.parametrize("stream", [ROBOT_EVENTS, ODD_EVENTS, list("ABCCABCCABCC")])
@pytest.mark.parametrize("name", ["library.json", "library.json.gz"])
def test_save_load_round_trip(tmp_path, make, stream, name):
    learner = make()
    learner.learn(stream)
    learner.save(tmp_path / name)
    loaded = load_learner(tmp_path / name)
    assert type(loaded) is type(learner) and len(loaded) == len(learner)
    assert loaded.to_dict() == learner.to_dict()
    assert predictions(loaded, stream) == predictions(learner, stream)
    assert type(loaded).load(tmp_path / name).to_dict() == loaded.to_dict()
    # it goes on learning exactly like the original
    assert loaded.learn(stream[::-1]).correct == learner.learn(stream[::-1]).correct
    assert loaded.to_dict() == learner.to_dict()


@given(st.lists(st.lists(st.sampled_from("ABC"), max_size=30), max_size=3))
def test_psl_save_load_gives_the_same_predictions(batch):
    psl = PSL()
    for sequence in batch:
        psl.learn(sequence)
    with tempfile.TemporaryDirectory() as folder:
        psl.save(Path(folder) / "psl.json")
        loaded = PSL.load(Path(folder) / "psl.json")
    probe = [event for sequence in batch for event in sequence]
    assert predictions(loaded, probe) == predictions(psl, probe)
    assert sorted(map(repr, loaded.hypotheses())) == sorted(map(repr, psl.hypotheses()))
    assert loaded.stats() == psl.stats()


def test_payload_is_plain_json_for_embedding():
    psl = PSL()
    psl.learn(ROBOT_EVENTS)
    payload = json.loads(json.dumps(psl.to_dict()))
    assert learner_from_dict(payload).predict([(10, -10)]) == (0, 1, 2, 0, 0, 0, 0, 0)
    with pytest.raises(ValueError, match="learner"):
        learner_from_dict({"learner": "Nope"})


def nested(depth: int) -> tuple:
    event: object = 1
    for _ in range(depth):
        event = (event,)
    return event


UNSTORABLE = [
    frozenset({1}),
    float("inf"),
    (1, ("deep", b"bytes")),
    b"raw",
    10**63,
    -(10**63),  # more digits than a file's reader takes
    nested(57),
    nested(5000),
]  # deeper than it takes; deeper than repr goes
UNSTORABLE_IDS = ["frozenset", "inf", "bytes-inside", "bytes", "big-int", "big-negative-int",
                  "nested-57", "nested-5000"]  # fmt: skip


@pytest.mark.parametrize("make", LEARNERS)
@pytest.mark.parametrize("bad", UNSTORABLE, ids=UNSTORABLE_IDS)
def test_an_event_that_cannot_be_stored_fails_at_save_and_writes_nothing(tmp_path, make, bad):
    """Big integers and deep tuples were saved, then refused by the reader (and 5000 deep
    escaped as a RecursionError)."""
    learner = make()
    learner.learn(["A", "B", "A"])
    path = tmp_path / "old.json"
    learner.save(path)
    before = path.read_bytes()
    learner.learn(["A", bad, "A"])
    with pytest.raises(ValueError, match="cannot be stored"):
        learner.save(path)
    with pytest.raises(ValueError, match="cannot be stored"):
        learner.save(tmp_path / "new.json")
    assert path.read_bytes() == before and not (tmp_path / "new.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.json"]


@pytest.mark.parametrize("make", LEARNERS)
def test_the_largest_storable_events_round_trip(tmp_path, make):
    stream = [10**63 - 1, -(10**63 - 1), nested(56)] * 3
    learner = make()
    learner.learn(stream)
    learner.save(tmp_path / "edge.json")
    assert predictions(load_learner(tmp_path / "edge.json"), stream) == predictions(learner, stream)


def test_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="missing.json: no such file"):
        load_learner(tmp_path / "missing.json")


def test_damaged_gzip_files_name_file_and_problem(tmp_path):
    PSL().save(tmp_path / "good.json.gz")
    data = (tmp_path / "good.json.gz").read_bytes()
    damaged = {
        "truncated.json.gz": data[: len(data) // 2],
        "flipped.json.gz": data[:-8] + bytes(b ^ 0xFF for b in data[-8:]),  # CRC and size
        "deflate.json.gz": data[:10] + b"\xff" * 20,  # an invalid deflate block (zlib.error)
    }
    for name, content in damaged.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(FileFormatError, match=f"{name}: corrupt gzip data"):
            load_learner(tmp_path / name)


def test_file_of_another_kind_or_version_or_learner(tmp_path):
    write_json_atomic(tmp_path / "other.json", {}, file_format="psl-gym-agent", version=1)
    with pytest.raises(FileFormatError, match="other.json: is a 'psl-gym-agent' file"):
        load_learner(tmp_path / "other.json")
    write_json_atomic(tmp_path / "v9.json", {"learner": "PSL"}, file_format=FILE_FORMAT, version=9)
    with pytest.raises(FileFormatError, match="version 9 is not supported"):
        PSL.load(tmp_path / "v9.json")
    SLearning().save(tmp_path / "s.json")
    with pytest.raises(
        FileFormatError, match="s.json: holds learner 'SLearning', expected one of PSL"
    ):
        PSL.load(tmp_path / "s.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="junk.json: not a psl-gym"):
        load_learner(tmp_path / "junk.json")


def good_psl_payload() -> dict:
    psl = PSL()
    psl.learn("ABCCABCCABCC")
    return psl.to_dict()


def corrupt(payload: dict, key: str, value) -> dict:
    return {**payload, key: value}


PSL_CORRUPTIONS = {
    "events not a list": ("events", {"0": "A"}, "'events' must be a list"),
    "event a dict": ("events", [{"a": 1}], "is not an event"),
    "nodes not rows": ("nodes", [[0]], "'nodes' row 0 must be a list of 2 integers"),
    "node event out of range": ("nodes", [[0, 99]], "index 99"),
    "node parent after it": ("nodes", [[2, 0], [0, 1]], "node 1 has parent 2"),
    "hypothesis row width": ("hypotheses", [[1, 0, 1]], "'hypotheses' row 0"),
    "hypothesis on the root": ("hypotheses", [[0, 0, 1, 0, 1]], "empty body"),
    "negative counts": ("hypotheses", [[1, 0, -1, 0, 1]], "impossible counts"),
    "bool where int": ("hypotheses", [[1, 0, True, 0, 1]], "'hypotheses' row 0"),
    "bad max_length": ("max_length", 0, "max_length"),
    "body beyond max_length": ("max_length", 1, "longer than max_length=1"),
    "bad mode": ("confidence_update", "sometimes", "confidence_update"),
    "bad clock": ("clock", "later", "'clock' must be an integer"),
}


@pytest.mark.parametrize("case", sorted(PSL_CORRUPTIONS))
def test_malformed_psl_file_names_file_and_problem(tmp_path, case):
    key, value, problem = PSL_CORRUPTIONS[case]
    path = tmp_path / "bad.json"
    write_json_atomic(
        path, corrupt(good_psl_payload(), key, value), file_format=FILE_FORMAT, version=1
    )
    with pytest.raises(FileFormatError, match="bad.json: malformed PSL learner: .*" + problem[:20]):
        load_learner(path)


@pytest.mark.parametrize("name", [[], {}, None, 3])
def test_a_learner_name_that_is_no_string_is_refused(tmp_path, name):
    path = tmp_path / "odd.json"
    write_json_atomic(path, {"learner": name}, file_format=FILE_FORMAT, version=1)
    with pytest.raises(FileFormatError, match="odd.json: holds learner"):
        load_learner(path)
    with pytest.raises(ValueError, match="no known 'learner'"):
        learner_from_dict({"learner": name})


def test_counts_too_big_for_the_library_are_refused(tmp_path):
    psl = PSL()
    psl.learn("ABAB")
    payload = psl.to_dict()
    payload["hypotheses"][0][2] = 2**63  # hits: PSL keeps them in 64-bit arrays
    path = tmp_path / "big.json"
    write_json_atomic(path, payload, file_format=FILE_FORMAT, version=1)
    with pytest.raises(FileFormatError, match="big.json: malformed PSL .*hypotheses"):
        PSL.load(path)


def test_duplicate_hypothesis_is_refused(tmp_path):
    payload = good_psl_payload()
    payload["hypotheses"] = payload["hypotheses"] + payload["hypotheses"][:1]
    path = tmp_path / "dup.json"
    write_json_atomic(path, payload, file_format=FILE_FORMAT, version=1)
    with pytest.raises(FileFormatError, match="repeats the head"):
        PSL.load(path)


@pytest.mark.parametrize(
    ("make", "key", "value", "problem"),
    [
        (SLearning, "patterns", [[5, 0, 1, 1]], "parent 5"),
        (SLearning, "patterns", [[0, 0, 0, 1]], "count 0"),
        (SLearning, "max_length", -1, "max_length"),
        (FirstOrderMarkov, "edges", [[0, 7, 1, 1]], "index 7"),
        (FirstOrderMarkov, "edges", "many", "'edges' must be a list"),
        (FirstOrderMarkov, "edges", [[0, 1, 2**70, 1]], "row 0 must be a list of 4 integers"),
        (SLearning, "clock", 2**70, "'clock' must be from 0"),
    ],
)
def test_malformed_baseline_files(tmp_path, make, key, value, problem):
    learner = make()
    learner.learn("ABAB")
    path = tmp_path / "bad.json.gz"
    write_json_atomic(
        path, corrupt(learner.to_dict(), key, value), file_format=FILE_FORMAT, version=1
    )
    with pytest.raises(FileFormatError, match="bad.json.gz: malformed .*" + problem):
        make.load(path)
