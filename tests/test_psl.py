"""PSL: the paper's example, the authors' regression, properties, agreement with brute force."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.learners import PSL
from psl_gym.learners.reference import BruteForcePSL


def library(learner) -> set[tuple]:
    return {(h.body, h.head, h.hits, h.misses) for h in learner.hypotheses()}


def records(learner) -> list[tuple]:
    """Everything a hypothesis holds, in a comparable order."""
    return sorted(
        (repr(h.body), repr(h.head), h.hits, h.misses, h.updated) for h in learner.hypotheses()
    )


def rules(learner) -> set[str]:
    return {"".join(h.body) + "⇒" + h.head for h in learner.hypotheses()}


# -- the paper and the authors' code ---------------------------------------------------------

# Sect. 3.1 on ABCCABCCA: at t (history e_1..e_t, learning e_{t+1}) the text creates ...
PAPER_STEPS = {
    1: {"A⇒B"},
    2: {"A⇒B", "B⇒C"},
    3: {"A⇒B", "B⇒C", "C⇒C"},
    4: {"A⇒B", "B⇒C", "C⇒C", "C⇒A"},
    5: {"A⇒B", "B⇒C", "C⇒C", "C⇒A"},  # "the predictions at t = 5 and t = 6 will be successful"
    6: {"A⇒B", "B⇒C", "C⇒C", "C⇒A"},
    7: {"A⇒B", "B⇒C", "C⇒C", "C⇒A", "BC⇒C"},  # C⇒A fails; h_new: (B, C) ⇒ C
}


@pytest.mark.parametrize("t", sorted(PAPER_STEPS))
def test_paper_example_creates_each_hypothesis_at_its_step(t):
    psl = PSL()
    trace = psl.learn("ABCCABCCA"[: t + 1])
    assert rules(psl) == PAPER_STEPS[t]
    wrong_at = {1, 2, 3, 4, 7}  # steps the text says fail (t = 1..3: nothing matches)
    assert [not c for c in trace.correct] == [step in wrong_at for step in range(1, t + 1)]


def test_paper_example_whole_sequence():
    psl = PSL()
    trace = psl.learn("ABCCABCCA")
    assert rules(psl) == {"A⇒B", "B⇒C", "C⇒C", "C⇒A", "BC⇒C"}
    assert trace.errors == 5 and trace.predictions == 8


def test_authors_regression_abccabccabcc():
    psl = PSL()
    trace = psl.learn("ABCCABCCABCC")
    assert library(psl) == {
        (("A",), "B", 3, 0),
        (("B",), "C", 3, 0),
        (("C",), "C", 1, 1),
        (("C",), "A", 2, 1),
        (("B", "C"), "C", 2, 0),
    }
    assert (trace.errors, trace.predictions, len(psl)) == (5, 11, 5)
    assert trace.sizes == [1, 2, 3, 4, 4, 4, 5, 5, 5, 5, 5]
    assert psl.stats() == {"size": 5, "mean_length": 1.2, "max_length": 2}


def test_history_does_not_run_across_sequences():
    psl = PSL()
    psl.learn("AB")
    trace = psl.learn("BA")  # B is first: no history, so B⇒A is not learned from "…B" + "A"
    assert trace.correct == [False] and rules(psl) == {"A⇒B", "B⇒A"}


def test_predict_reads_only_the_matching_tail_and_predict_sequence_feeds_back():
    psl = PSL()
    psl.learn("ABCCABCCABCC")
    assert psl.predict("") is None
    assert psl.predict("XYZ") is None
    assert psl.predict("XXXXBC") == "C"  # BC⇒C, longest match
    assert psl.predict_sequence("A", 7) == list("BCCABCC")
    assert psl.predict_sequence("Z", 3) == []


def test_train_until_stops_at_target_and_reports_every_pass():
    psl = PSL()
    results = psl.train_until(["XABCABD", "XABCABD"], target_accuracy=1.0, max_passes=10)
    assert [r.errors for r in results] == [7, 1, 0]
    assert [(r.events, r.predictions) for r in results] == [(14, 12)] * 3
    assert results[-1].accuracy == 1.0 and results[-1].size == len(psl)
    # At the start of "ABCABD" only bodies up to (A, B) exist, and AB is followed by C here but
    # by D in "CABD": PSL keeps choosing the more confident AB⇒D there, so it never gets to 100%.
    stuck = PSL().train_until(["ABCABD"] * 2, target_accuracy=1.0, max_passes=5)
    assert [r.errors for r in stuck] == [6, 2, 2, 2, 2]
    capped = PSL().train_until(["ABAC" * 5], target_accuracy=1.0, max_passes=1)
    assert len(capped) == 1


def test_max_length_bounds_the_bodies():
    psl = PSL(max_length=1)
    psl.learn("ABCCABCCABCC" * 3)
    assert psl.stats()["max_length"] == 1
    assert len(PSL(max_length=2).learn("AABAAB" * 5).correct) == 29


# -- bad input -------------------------------------------------------------------------------


def test_unhashable_event_names_event_and_position_and_learns_nothing():
    psl = PSL()
    with pytest.raises(TypeError, match=r"event \[1, 2\] at position 2 is not hashable"):
        psl.learn(["A", "B", [1, 2], "C"])
    assert len(psl) == 0
    with pytest.raises(TypeError, match="position 1"):
        psl.predict(["A", {}])
    with pytest.raises(TypeError, match="position 1"):  # match gave a bare TypeError
        psl.match(["A", {}])


def test_empty_and_single_event_sequences_give_empty_traces():
    psl = PSL()
    for sequence in ([], "A"):
        trace = psl.learn(sequence)
        assert (trace.errors, trace.correct, trace.sizes) == (0, [], [])
    assert psl.learn([]).events == 0 and len(psl) == 0


@pytest.mark.parametrize("bad", [0, -3, 1.5, True, "2"])
def test_bad_max_length_is_refused(bad):
    with pytest.raises(ValueError, match="max_length"):
        PSL(max_length=bad)


def test_bad_confidence_update_is_refused():
    with pytest.raises(ValueError, match="confidence_update"):
        PSL(confidence_update="paper")


# -- properties ------------------------------------------------------------------------------

events = st.sampled_from("ABC")
sequences = st.lists(events, max_size=40)


@given(st.lists(sequences, min_size=1, max_size=4), st.sampled_from(["authors", "matching"]))
def test_library_grows_only_on_a_wrong_prediction(batch, mode):
    psl = PSL(confidence_update=mode)
    for sequence in batch:
        before = len(psl)
        trace = psl.learn(sequence)
        for correct, size in zip(trace.correct, trace.sizes, strict=True):
            assert size - before in ((0,) if correct else (0, 1))
            before = size


@given(st.lists(st.sampled_from("ABCD"), min_size=1, max_size=4))
def test_periodic_sequence_is_eventually_predicted_without_error(period):
    # Each error after the first period adds a hypothesis of a periodic context (at most
    # len(period) ** 3 of them), and an error-free period repeats itself under the authors' rule.
    repeats = len(period) ** 3 + 3
    trace = PSL().learn(period * repeats)
    assert all(trace.correct[-len(period) :])


@given(
    st.lists(sequences, min_size=1, max_size=4),
    st.sampled_from(["authors", "matching"]),
    st.sampled_from([None, 1, 2, 3]),
    sequences,
)
def test_trie_agrees_with_brute_force(batch, mode, max_length, probe):
    psl = PSL(max_length=max_length, confidence_update=mode)
    oracle = BruteForcePSL(max_length=max_length, confidence_update=mode)
    for sequence in batch:
        trace, expected = psl.learn(sequence), oracle.learn(sequence)
        assert (trace.correct, trace.sizes) == (expected.correct, expected.sizes)
    assert records(psl) == records(oracle)
    for end in range(len(probe) + 1):
        assert psl.predict(probe[:end]) == oracle.predict(probe[:end])


@given(st.lists(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 1)), max_size=30), max_size=3))
def test_trie_agrees_with_brute_force_on_tuple_events(batch):
    psl, oracle = PSL(), BruteForcePSL()
    for sequence in batch:
        assert psl.learn(sequence).correct == oracle.learn(sequence).correct
    assert records(psl) == records(oracle)


def test_a_big_library_keeps_the_same_answers_as_brute_force():
    import random

    rng = random.Random(7)
    stream = [rng.choice("ABCD") if rng.random() < 0.3 else "ABCD"[i % 4] for i in range(1500)]
    psl, oracle = PSL(), BruteForcePSL()
    assert psl.learn(stream).correct == oracle.learn(stream).correct
    assert len(psl) == len(oracle) > 300
    assert records(psl) == records(oracle)


def test_learners_do_not_import_gymnasium():
    import ast
    from pathlib import Path

    import psl_gym.learners

    for path in Path(psl_gym.learners.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [alias.name for alias in node.names] + [getattr(node, "module", "") or ""]
                assert not any(name.split(".")[0] == "gymnasium" for name in names), path


@pytest.mark.parametrize("confidence_update", ["authors", "matching"])
def test_events_before_start_are_history_only(confidence_update):
    """What an agent did itself before a teacher took over is context, not demonstration."""
    psl = PSL(confidence_update=confidence_update)
    psl.learn("ABCCABCCABCC")
    before = {(h.body, h.head): (h.hits, h.misses) for h in psl.hypotheses()}
    trace = psl.learn("ABCCAB" + "X", start=6)  # only X is learned, after the history ABCCAB
    assert (trace.predictions, trace.errors) == (1, 1)
    after = {(h.body, h.head): (h.hits, h.misses) for h in psl.hypotheses()}
    new = set(after) - set(before)
    assert len(new) == 1 and next(iter(new))[1] == "X"  # one new hypothesis, for X
    changed = {key for key in before if after[key] != before[key]}
    if confidence_update == "authors":  # only the hypothesis that predicted X is charged a miss
        assert changed == {(("B",), "C")} and after[(("B",), "C")] == (3, 1)
    with pytest.raises(ValueError, match="start must be"):
        psl.learn("AB", start=0)


def test_specific_learning_keeps_a_correction_to_the_history_it_was_made_in():
    """After A the demonstrations always went on with B; a takeover after ZA went on with C."""
    plain, specific = PSL(), PSL()
    for psl, is_specific in ((plain, False), (specific, True)):
        psl.train_until(["XAB", "YAB"], target_accuracy=1.0)
        psl.learn("ZAC", start=2, specific=is_specific)
    assert plain.predict("XA") == "C"  # the short rival wins wherever A comes
    assert (specific.predict("XA"), specific.predict("ZA")) == ("B", "C")
    assert {str(h) for h in specific.hypotheses()} >= {"A⇒B (4,1)", "ZA⇒C (1,0)"}
    bounded = PSL(max_length=1)  # no room for a longer body: as without ``specific``
    bounded.train_until(["XAB", "YAB"], target_accuracy=1.0)
    bounded.learn("ZAC", start=2, specific=True)
    assert bounded.predict("XA") == "C"
    with pytest.raises(ValueError, match="authors"):
        PSL(confidence_update="matching").learn("AB", specific=True)
