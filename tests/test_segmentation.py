"""Segmenting a composite demonstration: a segment drives no farther than its context's
longest demonstration did (times ``SEGMENT_TRAVEL_MARGIN``), and the search finds the least
loss within that bound."""

import itertools
import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import psl_gym.agents.contexts as contexts
from psl_gym.agents.contexts import SEGMENT_TRAVEL_MARGIN, ContextAgent, sequence_travel
from psl_gym.agents.segmentation import bounded_least_loss_labels, least_loss_labels
from psl_gym.errors import FileFormatError

FAR, NEAR = (0,) * 8, (0, 0, 1, 1, 0, 0, 0, 0)
GO, STOP = (10, 10), (0, 0)


def drive(steps):
    return [FAR, *[event for _ in range(steps) for event in (GO, FAR)]]


def wait(steps):
    return [NEAR, *[event for _ in range(steps) for event in (STOP, NEAR)]]


def cost(loss, labels, switch_cost):
    switches = sum(a != b for a, b in zip(labels, labels[1:], strict=False))
    return float(sum(loss[k, c] for k, c in enumerate(labels))) + switch_cost * switches


def within(labels, moved, bounds):
    """Whether every maximal run of one label drives no farther than its bound."""
    start = 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            bound = bounds[labels[start]]
            if bound is not None and sum(moved[start:k]) > bound + 1e-9:
                return False
            start = k
    return True


problems = st.integers(1, 6).flatmap(
    lambda stages: st.tuples(
        st.lists(
            st.lists(st.floats(0, 1), min_size=3, max_size=3), min_size=stages, max_size=stages
        ),
        st.lists(st.sampled_from([0.0, 5.0, 10.0, 25.0]), min_size=stages, max_size=stages),
        st.lists(
            st.one_of(st.none(), st.sampled_from([0.0, 10.0, 20.0, 30.0])), min_size=3, max_size=3
        ),
        st.sampled_from([0.0, 0.5, 2.0]),
    )
)


@given(problems)
def test_the_bounded_search_finds_the_least_loss_within_the_bounds(problem):
    rows, moved, bounds, switch_cost = problem
    loss = np.array(rows)
    feasible = [
        labels
        for labels in itertools.product(range(3), repeat=len(rows))
        if within(labels, moved, bounds)
    ]
    labels = bounded_least_loss_labels(loss, switch_cost, moved, bounds)
    assert len(labels) == len(rows)
    if not feasible:  # a stage drives farther than every bound: the unbounded labels
        assert labels == least_loss_labels(loss, switch_cost)
        return
    assert within(labels, moved, bounds)
    best = min(cost(loss, candidate, switch_cost) for candidate in feasible)
    assert cost(loss, labels, switch_cost) == pytest.approx(best)


@given(problems)
def test_without_bounds_the_search_costs_what_plain_viterbi_does(problem):
    rows, moved, _, switch_cost = problem
    loss = np.array(rows)
    plain = least_loss_labels(loss, switch_cost)
    bounded = bounded_least_loss_labels(loss, switch_cost, moved, [None] * 3)
    assert cost(loss, bounded, switch_cost) == pytest.approx(cost(loss, plain, switch_cost))


def test_a_context_never_drives_a_segment_longer_than_its_demonstrations():
    # "drive" was shown driving 10 stages (travel 100); the composite drives 30 stages before
    # the wait: unbounded, "drive" would take all 30
    agent = ContextAgent.fit({"drive": [drive(10)], "wait": [wait(10)]}, [])
    assert agent.agents[0].training["longest_travel"] == sequence_travel(drive(10)) == 100
    composite = drive(30) + wait(20)[1:]
    labels = agent.segment(composite)
    moved = [0.0] + [contexts.travel(action) for action in composite[1::2]]
    assert within(labels[1:], moved[1:], [SEGMENT_TRAVEL_MARGIN * 100, None])
    assert labels[-1] == 1 and 1 in labels[1:30]  # "wait" takes some of the driving
    agent._travels = [None, None]  # as an agent from a file without the bound
    unbounded = agent.segment(composite)
    assert unbounded[:31] == [0] * 31


def test_no_labelling_within_the_bounds_gives_the_unbounded_one():
    loss = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    assert bounded_least_loss_labels(loss, 0.5, [10.0] * 3, [5.0, 5.0]) == [0, 1, 1]
    assert least_loss_labels(loss, 0.5) == [0, 1, 1]


def test_each_stage_is_bounded_by_the_travel_of_its_own_action(monkeypatch):
    agent = ContextAgent.fit({"drive": [drive(10)], "wait": [wait(10)]}, [])
    composite = [FAR, STOP, FAR, (10, 0), NEAR, GO, FAR, (-5, 5), NEAR, GO, FAR]
    seen = {}

    def spy(loss, switch_cost, moved, bounds):
        seen.update(rows=len(loss), moved=list(moved), bounds=list(bounds))
        return [0] * len(loss)

    monkeypatch.setattr(contexts, "bounded_least_loss_labels", spy)
    assert agent.segment(composite) == [0] * 6  # stage 0 (the reset view) as stage 1
    # row k - 1 is stage k, whose action is composite[2k - 1]: (0,0), (10,0), (10,10), ...
    assert seen == {"rows": 5, "moved": [0.0, 5.0, 10.0, 0.0, 10.0], "bounds": [125.0, None]}


def test_the_bound_is_saved_and_a_file_without_it_segments_unbounded(tmp_path):
    path = tmp_path / "two.json"
    agent = ContextAgent.fit({"drive": [drive(10)], "wait": [wait(10)]}, [])
    agent.save(path)
    loaded = ContextAgent.load(path)
    composite = drive(30) + wait(20)[1:]
    assert loaded.segment(composite) == agent.segment(composite)
    document = json.loads(path.read_text())
    for entry in document["contexts"]:
        del entry["training"]["longest_travel"]
    path.write_text(json.dumps(document))
    assert ContextAgent.load(path).segment(composite)[:31] == [0] * 31


@pytest.mark.parametrize("value", [-1.0, "100", True, [100]])
def test_a_damaged_bound_is_refused_at_load(tmp_path, value):
    path = tmp_path / "two.json"
    ContextAgent.fit({"drive": [drive(10)], "wait": [wait(10)]}, []).save(path)
    document = json.loads(path.read_text())
    document["contexts"][0]["training"]["longest_travel"] = value
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="longest_travel"):
        ContextAgent.load(path)


def test_hindsight_segments_with_the_switch_cost_the_upper_layer_was_trained_with(tmp_path):
    # "wait" explains the driving nearly as well (a near view now and then): a cheap switch
    # splits the drive, a dear one does not
    nudged = [FAR] + [GO, FAR, GO, NEAR] * 6
    composite = nudged + wait(10)[1:]
    fitted = {
        cost: ContextAgent.fit(
            {"drive": [drive(30)], "wait": [wait(10)]}, [composite], switch_cost=cost
        )
        for cost in (0.1, 40.0)
    }
    for cost, agent in fitted.items():
        assert agent.switch_cost == cost == agent.training["switch_cost"]
        assert agent.segment(composite) == agent.segment(composite, switch_cost=cost)
        path = tmp_path / f"{cost}.json"
        agent.save(path)
        assert ContextAgent.load(path).segment(composite) == agent.segment(composite)
    cheap, dear = (fitted[cost].segment(composite) for cost in (0.1, 40.0))
    assert cheap != dear
    alone = ContextAgent.fit({"drive": [drive(30)], "wait": [wait(10)]}, switch_cost=0.1)
    assert alone.switch_cost == 0.1 and alone.segment(composite) == cheap  # no upper layer
    made = ContextAgent(dict(zip(alone.contexts, alone.agents, strict=True)))
    assert made.switch_cost == contexts.DEFAULT_SWITCH_COST == 15.0


@pytest.mark.parametrize("cost", [-1, "20", True, 1e7, None])
def test_a_damaged_switch_cost_is_refused_at_fit_and_at_load(tmp_path, cost):
    parts = {"drive": [drive(10)], "wait": [wait(10)]}
    if cost is not None:
        with pytest.raises(ValueError, match="switch_cost must be a number from 0 to 1e"):
            ContextAgent.fit(parts, [drive(5) + wait(5)[1:]], switch_cost=cost)
    path = tmp_path / "two.json"
    ContextAgent.fit(parts, [drive(5) + wait(5)[1:]]).save(path)
    document = json.loads(path.read_text())
    document["training"]["switch_cost"] = cost
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="switch_cost"):
        ContextAgent.load(path)


@pytest.mark.parametrize("composites", [[], [drive(5) + wait(5)[1:]]])
def test_a_file_that_does_not_record_its_switch_cost_segments_at_the_old_default(
    tmp_path, composites
):
    path = tmp_path / "two.json"
    composite = drive(10) + [STOP, NEAR] * 24 + drive(10)[1:]  # segmented otherwise at 10, 15
    agent = ContextAgent.fit({"drive": [drive(30)], "wait": [wait(10)]}, composites)
    agent.save(path)
    document = json.loads(path.read_text())
    del document["training"]["switch_cost"]
    path.write_text(json.dumps(document))
    old = ContextAgent.load(path)
    assert old.switch_cost == contexts.UNRECORDED_SWITCH_COST == 10.0
    assert old.segment(composite) == agent.segment(composite, switch_cost=10.0)
    assert old.segment(composite) != agent.segment(composite)  # the new agent's: 15
