"""Corrections learned on line are tested against the demonstrations (psl_gym.learners.evidence
and ``PSLAgent.learn_stages``)."""

import json
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psl_gym.agents.encoding import EPISODE_START
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.errors import FileFormatError
from psl_gym.learners import PSL
from psl_gym.learners.evidence import Occurrences, new_hypotheses, weigh

streams = st.lists(
    st.lists(st.sampled_from("ABC"), min_size=1, max_size=25), min_size=1, max_size=4
)


def scanned(sequences, body):
    """What followed ``body`` in ``sequences``, by a scan."""
    counts, length = Counter(), len(body)
    for events in sequences:
        for t in range(length, len(events)):
            if tuple(events[t - length : t]) == tuple(body):
                counts[events[t]] += 1
    return counts


@settings(max_examples=150, deadline=None)
@given(trained=streams, taught=streams)
def test_the_table_counts_what_a_scan_counts_for_every_body_the_library_holds(trained, taught):
    psl = PSL()
    psl.train_until(trained, max_passes=3)
    occurrences = Occurrences(psl, trained)
    for events in taught:  # nodes made after the table was built, as corrections are
        psl.learn(events, specific=True)
    for body, _ in psl._walk():
        assert occurrences.counts(body) == scanned(trained, body), body


@settings(max_examples=100, deadline=None)
@given(trained=streams, taught=st.lists(st.sampled_from("ABCD"), min_size=2, max_size=25))
def test_new_hypotheses_are_the_ones_learn_made(trained, taught):
    psl = PSL()
    psl.train_until(trained, max_passes=2)
    before = {(h.body, h.head) for h in psl.hypotheses()}
    size = len(psl)
    trace = psl.learn(taught, specific=True)
    made = {(body, psl._heads[n]) for n, body in new_hypotheses(psl, taught, 1, size, trace.sizes)}
    assert made == {(h.body, h.head) for h in psl.hypotheses()} - before


def test_weigh_leaves_a_correction_the_demonstrations_agree_with_or_never_saw():
    psl = PSL()
    psl.learn("XABXAB")
    assert weigh(psl, 0, ("X",), Counter()) == "novel"
    assert weigh(psl, 0, ("X",), Counter({"A": 2})) == "agreed"
    assert weigh(psl, 0, ("X",), Counter({"C": 2, "A": 2})) == "agreed"  # a tie
    assert [str(h) for h in psl.hypotheses()] == ["X⇒A (2,0)", "A⇒B (2,0)", "B⇒X (1,0)"]


def test_weigh_counts_a_contradiction_where_the_node_has_the_demonstrated_head_already():
    psl = PSL()
    psl.learn("XAXAXAXC")  # X⇒A, then X⇒C beside it
    number = next(n for n, head in enumerate(psl._heads) if head == "C")
    assert weigh(psl, number, ("X",), Counter({"A": 5, "C": 1})) == "contradicted"
    counts = {h.head: (h.hits, h.misses) for h in psl.hypotheses() if h.body == ("X",)}
    assert counts == {"A": (3, 1), "C": (2, 5)}  # A kept as learned; C counts the 6 places


# ------------------------------------------------------------------ the agent

FAR, SIDE, NEAR, ODD = (0,) * 8, (1,) + (0,) * 7, (1,) * 8, (2,) * 8
FORWARD, LEFT, RIGHT, STOP = (5, 5), (-3, 3), (3, -3), (0, 0)
# the demonstrations: after driving forward to a wall, always turn left
DEMOS = [[FAR, FORWARD, FAR, FORWARD, NEAR, LEFT, SIDE, LEFT, FAR, STOP]] * 4


def trained_agent() -> PSLAgent:
    agent = PSLAgent()
    agent.fit(DEMOS)
    return agent


def test_a_correction_the_demonstrations_contradict_does_not_override_them():
    tested, untested = trained_agent(), trained_agent()
    untested.demonstrations = []  # learns takeovers untested (as an agent file before version 4)
    context = [FAR, FORWARD, FAR, FORWARD, NEAR]  # the demonstrations' own history
    for agent in (tested, untested):
        agent.learn_stages(context, [RIGHT, SIDE])  # the coach turned right here, once
    history = [EPISODE_START, *context]
    assert untested.library.predict(history) == RIGHT
    assert tested.library.predict(history) == LEFT
    # the turn right was contradicted; (RIGHT)⇒SIDE, never demonstrated, is novel
    assert tested.training["corrections"] == {"novel": 1, "agreed": 0, "contradicted": 1}


def test_a_correction_after_a_history_the_demonstrations_never_had_applies():
    agent = trained_agent()
    context = [FAR, STOP, NEAR]  # stopped before the wall: never demonstrated
    assert agent.library.predict([EPISODE_START, *context]) == LEFT
    agent.learn_stages(context, [RIGHT, SIDE])
    assert agent.library.predict([EPISODE_START, *context]) == RIGHT
    assert agent.library.predict([EPISODE_START, FAR, FORWARD, NEAR]) == LEFT  # elsewhere: kept
    assert agent.training["corrections"] == {"novel": 2, "agreed": 0, "contradicted": 0}


def test_demonstrations_survive_the_agent_file_and_a_loaded_agent_tests_alike(tmp_path):
    agent = trained_agent()
    agent.save(tmp_path / "a.json")
    loaded = PSLAgent.load(tmp_path / "a.json")
    assert loaded.demonstrations == agent.demonstrations
    assert loaded.demonstrations[0][0] == EPISODE_START
    for each in (agent, loaded):
        each.learn_stages([FAR, FORWARD, FAR, FORWARD, NEAR], [RIGHT, SIDE])
        each.learn_stages([FAR, STOP, NEAR], [RIGHT, SIDE])
    assert loaded.library.to_dict() == agent.library.to_dict()
    assert loaded.training["corrections"] == agent.training["corrections"]


def test_an_agent_file_of_version_3_loads_and_learns_takeovers_untested(tmp_path):
    path = tmp_path / "a.json"
    trained_agent().save(path)
    document = json.loads(path.read_text())
    del document["demonstrations"]
    document["version"] = 3
    path.write_text(json.dumps(document))
    old = PSLAgent.load(path)
    assert old.demonstrations == []
    old.learn_stages([FAR, FORWARD, FAR, FORWARD, NEAR], [RIGHT, SIDE])
    assert old.library.predict([EPISODE_START, FAR, FORWARD, FAR, FORWARD, NEAR]) == RIGHT
    assert "corrections" not in old.training


@pytest.mark.parametrize(
    "demonstrations, problem",
    [
        ([], "must be an object"),
        ({"events": [[0] * 8]}, "lists 'events' and 'sequences'"),
        ({"events": [[9] * 8], "sequences": [[0]]}, "no observation or action"),
        ({"events": [[0] * 8], "sequences": [[0, 1]]}, "outside 0..0"),
        ({"events": [[0] * 8], "sequences": [[0, True]]}, "list of event indices"),
        ({"events": [[0] * 8], "sequences": [0]}, "list of event indices"),
    ],
)
def test_damaged_demonstrations_are_a_clear_error(tmp_path, demonstrations, problem):
    path = tmp_path / "a.json"
    trained_agent().save(path)
    document = json.loads(path.read_text())
    document["demonstrations"] = demonstrations
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=problem):
        PSLAgent.load(path)


@pytest.mark.parametrize(
    "key, value",
    [
        ("online_events", None),
        ("online_events", "3"),
        ("longest_stand", 2.5),
        ("passes", "x"),
        ("longest_stand", None),
    ],
)
def test_training_counts_the_agent_computes_with_must_be_whole_numbers(tmp_path, key, value):
    path = tmp_path / "a.json"
    agent = trained_agent()
    agent.learn_stages([FAR, STOP, NEAR], [RIGHT, SIDE])
    agent.save(path)
    document = json.loads(path.read_text())
    document["training"][key] = value
    path.write_text(json.dumps(document))
    if key == "passes" or (key == "longest_stand" and value is None):  # not computed with / unknown
        PSLAgent.load(path).learn_stages([FAR, STOP, NEAR], [LEFT, SIDE])
        return
    with pytest.raises(FileFormatError, match=f"training '{key}' must be a whole number"):
        PSLAgent.load(path)


@pytest.mark.parametrize("tally", [[], 3, {"novel": "x"}, {"novel": -1}, {"other": 1}])
def test_a_damaged_corrections_tally_is_a_clear_error(tmp_path, tally):
    path = tmp_path / "a.json"
    trained_agent().save(path)
    document = json.loads(path.read_text())
    document["training"]["corrections"] = tally
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="'corrections' must count"):
        PSLAgent.load(path)


def test_fitting_again_tests_against_every_demonstration_with_a_new_table():
    agent = trained_agent()
    agent.learn_stages([FAR, STOP, NEAR], [RIGHT, SIDE])
    assert agent.training["corrections"]["contradicted"] == 0  # never demonstrated: novel
    agent.fit([[FAR, STOP, NEAR, LEFT, SIDE]] * 3)  # now it is, with the other turn
    assert len(agent.demonstrations) == len(DEMOS) + 3 and agent._occurrences is None
    agent.learn_stages([SIDE, LEFT, FAR, STOP, NEAR], [RIGHT, SIDE])
    assert len(agent._occurrences.sequences) == len(DEMOS) + 3
    assert agent.training["corrections"]["contradicted"] == 1
    assert agent.library.predict([EPISODE_START, FAR, STOP, NEAR]) == LEFT


def test_a_replaced_library_gets_a_new_table():
    agent = trained_agent()
    agent.learn_stages([FAR, STOP, NEAR], [RIGHT, SIDE])
    agent.library = PSL()
    agent.library.train_until(agent.demonstrations)
    agent.learn_stages([FAR, FORWARD, FAR, FORWARD, NEAR], [RIGHT, SIDE])
    assert agent._occurrences.library is agent.library
    assert agent.training["corrections"]["contradicted"] == 1


def test_a_matching_library_learns_takeovers_untested():
    agent = PSLAgent(PSL(confidence_update="matching"))
    agent.fit(DEMOS)
    assert agent.demonstrations and not agent.tests_corrections
    agent.learn_stages([FAR, FORWARD, FAR, FORWARD, NEAR], [RIGHT, SIDE])
    assert "corrections" not in agent.training
