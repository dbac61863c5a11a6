"""Fuzz the files psl-gym loads: damaged and hostile agent (PSL, two-layer, baseline), learner,
dataset metadata and sequence files.

Each case starts from a good file and mutates it: truncation, byte flips, a field of the wrong
type, deep nesting, numbers too long or too big, gzip (damaged, or a bomb past a limit set low
here). Every load must end in ``FileFormatError``/``InputError`` or a usable object, within a
generous time bound, and change nothing on disk.
"""

from __future__ import annotations

import copy
import functools
import gzip
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fuzzing import fuzz_settings, outcome
from helpers import FAKE_ID, DriveToWall
from hypothesis import given
from hypothesis import strategies as st

from psl_gym import fileio
from psl_gym.agents.loading import load_agent
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.data import datasets, metadata
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.errors import FileFormatError, InputError
from psl_gym.experiments.comparison import read_sequence_file, write_sequence_file
from psl_gym.learners import PSL, FirstOrderMarkov, SLearning, load_learner

TIME_BOUND_S = 30.0  # a load takes milliseconds; this only proves it does not hang
SMALL_LIMIT = 64 * 1024  # the inflated-size limit while fuzzing (the good files are smaller)
MUTATIONS = ("truncate", "flip", "field", "nest", "number", "gzip", "bomb")
SENTINEL = "\u0000raw\u0000"

HOSTILE_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.sampled_from([-1, 0, 1, 2, 127, 128, 2**31, 2**62, 2**63, 10**12, 1e300, -1e300, 0.5]),
    st.text(max_size=12),
    st.sampled_from(["NaN", "fast", "Box", "psl-agent", "", "../../etc/passwd"]),
    st.lists(st.integers(-3, 3), max_size=9),
    st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=3),
    st.dictionaries(st.sampled_from(["type", "shape", "n", "id"]), st.integers(-2, 10**6)),
)


@st.composite
def json_path(draw: Any, document: Any, fields: list[list[Any]] | None = None) -> list[Any]:
    """A path to a value in ``document``: top level, or down through keys and indices."""
    if fields is not None:
        return draw(st.sampled_from(fields))
    path: list[Any] = []
    value = document
    while isinstance(value, dict | list) and value and draw(st.integers(0, 4)):
        key = draw(st.sampled_from(sorted(value) if isinstance(value, dict) else range(len(value))))
        path.append(key)
        value = value[key]
    return path


def replaced(document: Any, path: list[Any], value: Any) -> Any:
    if not path:
        return value
    document = copy.deepcopy(document)
    parent = document
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    return document


def dumps(document: Any, raw: str | None = None) -> bytes:
    """The JSON text of ``document``; ``raw`` stands for the sentinel string, unquoted."""
    text = json.dumps(document)
    if raw is not None:
        text = text.replace(json.dumps(SENTINEL), raw)
    return text.encode("utf-8")


@st.composite
def mutated(draw: Any, document: Any, fields: list[list[Any]] | None = None) -> tuple[str, bytes]:
    """(mutation, file bytes) made from the good ``document``."""
    kind = draw(st.sampled_from(MUTATIONS))
    text = dumps(document)
    if kind == "truncate":
        return kind, text[: draw(st.integers(0, len(text) - 1))]
    if kind == "flip":
        data = bytearray(text)
        for position in draw(st.lists(st.integers(0, len(text) - 1), min_size=1, max_size=8)):
            data[position] ^= draw(st.integers(1, 255))
        return kind, bytes(data)
    path = draw(json_path(document, fields))
    if kind == "field":
        return kind, dumps(replaced(document, path, draw(HOSTILE_VALUES)))
    if kind == "nest":
        depth = draw(st.sampled_from([63, 64, 65, 100, 900, 5000, 60_000]))
        return kind, dumps(replaced(document, path, SENTINEL), "[" * depth + "]" * depth)
    if kind == "number":
        digits = draw(st.sampled_from([19, 20, 64, 65, 400, 4301, 20_000]))
        number = draw(st.sampled_from(["9" * digits, "-" + "9" * digits, f"1e{digits}", "1e-400"]))
        return kind, dumps(replaced(document, path, SENTINEL), number)
    data = gzip.compress(text, mtime=0)
    if kind == "gzip":  # a whole, cut or flipped gzip stream
        cut = draw(st.integers(0, len(data)))
        flips = draw(st.lists(st.integers(0, len(data) - 1), max_size=3))
        damaged = bytearray(data[:cut] if cut >= 2 else data)
        for position in flips:
            if position < len(damaged):
                damaged[position] ^= 0x55
        return kind, bytes(damaged)
    # a bomb: the good document padded past the limit, a few kB on disk
    padding = " " * draw(st.integers(SMALL_LIMIT, 16 * SMALL_LIMIT))
    return kind, gzip.compress(dumps(replaced(document, ["padding"], padding)), mtime=0)


def snapshot(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every file under ``folder``: mode, size and content digest."""
    files = {}
    for path in sorted(folder.rglob("*")):
        status = path.lstat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else ""
        files[str(path.relative_to(folder))] = (status.st_mode, status.st_size, digest)
    return files


def load_case(suite: str, load: Any, path: Path, data: bytes, watched: Path) -> Any:
    """Write ``data`` to ``path``, load it; the outcome is tallied; returns the object or None."""
    path.write_bytes(data)
    before = snapshot(watched)
    start = time.perf_counter()
    result = None
    try:
        result = load(path)
        kind = "ok"
    except (FileFormatError, InputError) as exc:
        kind = type(exc).__name__
        assert str(path.name) in str(exc) or "dataset" in str(exc)
        assert len(str(exc)) < 2000  # a message, not a dump of the file
    assert time.perf_counter() - start < TIME_BOUND_S
    assert snapshot(watched) == before
    outcome(suite, kind)
    return result


@pytest.fixture()
def low_limit(monkeypatch):
    monkeypatch.setattr(fileio, "MAX_INFLATED_BYTES", SMALL_LIMIT)
    monkeypatch.setattr(metadata, "MAX_METADATA_BYTES", SMALL_LIMIT)


def good_document(save: Any, folder: Path) -> dict:
    save(folder / "good.json")
    return json.loads((folder / "good.json").read_text())


# ------------------------------------------------------------------ agent files

EVENTS = [(0,) * 8, (20, 20), (0, 0, 1, 1, 0, 0, 0, 0), (10, 10), (0, 0, 2, 2, 0, 0, 0, 0), (0, 0)]


def good_agent() -> PSLAgent:
    agent = PSLAgent(
        observation_space=observation_space(), action_space=action_space(), env_ids=[FAKE_ID]
    )
    agent.fit([EVENTS, EVENTS[:4]], max_passes=3)
    agent.learn_stages(EVENTS[:3], [(20, 20), EVENTS[0]])  # a tested correction on file too
    return agent


@fuzz_settings()
@given(data=st.data())
def test_fuzz_agent_files(tmp_path, low_limit, data):
    document = good_document(good_agent().save, tmp_path)
    kind, content = data.draw(mutated(document))
    agent = load_case("files-agent", PSLAgent.load, tmp_path / "agent.json", content, tmp_path)
    if agent is not None:  # a valid agent drives, and learns a takeover
        action, _ = agent.predict(np.zeros(8, dtype=np.float32), deterministic=True)
        assert action_space().contains(np.asarray(action, dtype=np.float32))
        agent.learn_stages(EVENTS[:3], EVENTS[3:])  # tested against its demonstrations


# ------------------------------------------------------------------ two-layer agent files


@functools.cache
def good_context_document() -> dict:
    import tempfile

    from psl_gym.agents.contexts import ContextAgent

    waiting = [(0,) * 8, (0, 0), (0,) * 8, (0, 0), (0,) * 8]
    agent = ContextAgent.fit(
        {"drive": [EVENTS], "wait": [waiting]},
        [EVENTS + waiting[1:]],
        observation_space=observation_space(),
        action_space=action_space(),
    )
    with tempfile.TemporaryDirectory() as folder:
        return good_document(agent.save, Path(folder))


@fuzz_settings()
@given(data=st.data())
def test_fuzz_context_agent_files_through_load_agent(tmp_path, low_limit, data):
    kind, content = data.draw(mutated(good_context_document()))
    agent = load_case("files-contexts", load_agent, tmp_path / "two.json", content, tmp_path)
    if agent is not None:  # a valid agent drives
        action, state = agent.predict(np.zeros(8, dtype=np.float32), deterministic=True)
        assert action_space().contains(np.asarray(action, dtype=np.float32))
        agent.predict(np.full(8, 600.0, dtype=np.float32), state, deterministic=True)


# ------------------------------------------------------------------ learner files

LEARNERS = {"PSL": PSL, "SLearning": SLearning, "FirstOrderMarkov": FirstOrderMarkov}


@fuzz_settings()
@given(data=st.data(), name=st.sampled_from(sorted(LEARNERS)))
def test_fuzz_learner_files(tmp_path, low_limit, data, name):
    learner = LEARNERS[name]()
    learner.learn(["A", "B", (1, ("x", None)), 2.5, "A", "B", True, None] * 3)
    document = good_document(learner.save, tmp_path)
    kind, content = data.draw(mutated(document))
    loaded = load_case("files-learner", load_learner, tmp_path / "l.json", content, tmp_path)
    if loaded is not None:
        loaded.predict(["A", "B"])
        loaded.learn(["A", "C"])


# ------------------------------------------------------------------ baseline agent files


@functools.cache
def good_baseline_document() -> dict:
    import tempfile

    import torch

    from psl_gym.agents.baseline import BaselineAgent, StageFeatures, make_policy_network

    torch.manual_seed(0)  # the same good file for every case
    features, commands = StageFeatures(2), [(20, 20), (0, 0)]
    agent = BaselineAgent(
        "bc", make_policy_network(features, commands, [4]), features=features, commands=commands
    )
    with tempfile.TemporaryDirectory() as folder:
        return good_document(agent.save, Path(folder))


@fuzz_settings(examples=20)
@given(data=st.data())
def test_fuzz_baseline_files_through_load_agent(tmp_path, low_limit, data):
    pytest.importorskip("stable_baselines3")
    document = good_baseline_document()
    envelope = [[], ["format"], ["version"], ["tensors"]]  # its inner format may change
    kind, content = data.draw(mutated(document, envelope))
    if kind == "flip":  # flips only in the envelope's first bytes, not in the settings
        content = content[:40] + dumps(document)[40:]
    loaded = load_case("files-baseline", load_agent, tmp_path / "b.json", content, tmp_path)
    if loaded is not None:
        loaded.predict(np.zeros(8, dtype=np.float32), deterministic=True)


# ------------------------------------------------------------------ dataset metadata


@pytest.fixture()
def recorded(datasets_path):
    from psl_gym.experiments.recording import record_dataset

    record_dataset(FAKE_ID, "fuzz-v0", episodes=1, agent=DriveToWall(), progress=False)
    return datasets.dataset_path("fuzz-v0") / "data" / "metadata.json"


INNER_SPECS = ["env_spec", "eval_env_spec", "observation_space", "action_space"]


@fuzz_settings()
@given(data=st.data())
def test_fuzz_dataset_metadata(recorded, low_limit, data):
    good = recorded.read_bytes()
    document = json.loads(good)
    field = data.draw(st.sampled_from([None, *INNER_SPECS]))
    if field is None:
        kind, content = data.draw(mutated(document))
    else:  # a JSON string inside the metadata: mutate what it holds
        _, inner = data.draw(mutated(json.loads(document[field])))
        content = dumps({**document, field: inner.decode("utf-8", "replace")})
    try:
        dataset = load_case(
            "files-metadata", lambda _: datasets.load_dataset("fuzz-v0"), recorded, content,
            recorded.parents[2],
        )  # fmt: skip
        if dataset is not None:
            assert len(dataset[0].actions) > 0
    finally:
        recorded.write_bytes(good)


# ------------------------------------------------------------------ sequence files


@fuzz_settings()
@given(data=st.data())
def test_fuzz_json_sequence_files(tmp_path, low_limit, data):
    write_sequence_file(tmp_path / "good.json", [["A", "B", (1, 2)], [None, True, 2.5]])
    document = json.loads((tmp_path / "good.json").read_text())
    kind, content = data.draw(mutated(document))
    sequences = load_case(
        "files-sequences", read_sequence_file, tmp_path / "s.json", content, tmp_path
    )
    if sequences is not None:
        assert sequences and all(isinstance(sequence, list) for sequence in sequences)


@fuzz_settings()
@given(
    content=st.one_of(
        st.binary(max_size=300),
        st.text(max_size=300).map(lambda text: text.encode("utf-8", "surrogatepass")),
        st.integers(SMALL_LIMIT // 4, 4 * SMALL_LIMIT).map(lambda n: gzip.compress(b"A " * n)),
    )
)
def test_fuzz_text_sequence_files(tmp_path, low_limit, content):
    sequences = load_case(
        "files-sequences", read_sequence_file, tmp_path / "s.txt", content, tmp_path
    )
    if sequences is not None:
        assert all(isinstance(event, str) for sequence in sequences for event in sequence)
