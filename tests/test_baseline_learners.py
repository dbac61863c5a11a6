"""S-Learning and the first-order Markov model on small sequences checked by hand."""

from __future__ import annotations

import pytest

from psl_gym.learners import PSL, FirstOrderMarkov, SLearning


def test_slearning_parses_like_lz78_and_predicts_only_from_the_past():
    # ABABABAB, m = 3: A new | B new | A (+AB) | B (+BA) | AB (+ABA) | AB (end: no extension)
    s = SLearning(max_length=3)
    trace = s.learn("ABABABAB")
    assert s.patterns() == {("A",): 2, ("B",): 2, ("A", "B"): 3, ("B", "A"): 1, ("A", "B", "A"): 1}
    # AB is only learned once the B after the second A is seen, so event 5 is the first hit
    assert trace.correct == [False, False, False, False, True, True, True]
    assert trace.sizes == [2, 2, 3, 4, 4, 5, 5]
    assert (trace.errors, len(s)) == (4, 5)


def test_slearning_prediction_longest_match_then_count():
    s = SLearning(max_length=3)
    s.learn("ABABABAB")
    assert s.predict("ABA") == "B"  # "A" starts AB, ABA (BA has no continuation)
    assert s.predict("XAB") == "A"  # "AB" starts ABA: longer than "B" starting BA
    assert s.predict("C") is None and s.predict("") is None
    assert s.predict_sequence("A", 3) == ["B", "A", "B"]


def test_slearning_ties_go_to_the_higher_count_then_the_more_recent():
    s = SLearning(max_length=2)
    s.learn("ABACAB")  # A | B | A (+AC) | C | A (+AB) | B
    counts = s.patterns()
    assert counts[("A", "C")] == counts[("A", "B")] == 1
    assert s.predict("A") == "B"  # same count: AB is the more recent
    s.learn("ACACAC")  # AC | AC | AC: at m = 2, counted without extension
    assert s.patterns()[("A", "C")] == 4 and len(s) == 5
    assert s.predict("A") == "C"


def test_slearning_keeps_growing_up_to_m_where_psl_would_stop():
    s = SLearning(max_length=4)
    sizes = [len(s)]
    for _ in range(6):
        s.learn("ABC" * 4)
        sizes.append(len(s))
    assert max(len(p) for p in s.patterns()) == 4
    assert sizes == sorted(sizes) and sizes[-1] > sizes[1]


def test_markov_counts_edges_and_predicts_the_most_frequent_successor():
    markov = FirstOrderMarkov()
    trace = markov.learn("ABACAB")
    assert markov.counts() == {("A", "B"): 2, ("B", "A"): 1, ("A", "C"): 1, ("C", "A"): 1}
    # A: none | B: none | A->B says B, C came | C: none | A->B, A->C tie, C more recent: wrong
    assert trace.correct == [False, False, False, False, False]
    assert len(markov) == 4 and markov.predict("A") == "B"
    assert markov.learn("CAB").correct == [True, True]
    assert markov.predict_sequence("B", 4) == ["A", "B", "A", "B"]


def test_markov_tie_goes_to_the_most_recent_successor():
    markov = FirstOrderMarkov()
    markov.learn("ABAC")
    assert markov.predict("A") == "C"
    markov.learn("AB")
    assert markov.predict("A") == "B"


@pytest.mark.parametrize("make", [PSL, SLearning, FirstOrderMarkov])
def test_no_match_is_never_a_right_prediction_even_of_a_none_event(make):
    """S-Learning's "nothing matches" was None, so an unseen None event counted as predicted."""
    assert make().learn(["A", None]).correct == [False]
    assert make().learn([None, "A"]).correct == [False]


@pytest.mark.parametrize("make", [PSL, SLearning, FirstOrderMarkov])
def test_an_event_not_equal_to_itself_is_refused_before_anything_is_learned(make):
    """NaN is found by identity but never equal, so PSL grew a hypothesis at every one."""
    learner = make()
    nan = float("nan")
    with pytest.raises(ValueError, match="event nan at position 3 is not equal to itself"):
        learner.learn([0, 1, 0, nan] * 5)
    assert len(learner) == 0


@pytest.mark.parametrize("make", [SLearning, FirstOrderMarkov])
def test_bad_input(make):
    learner = make()
    with pytest.raises(TypeError, match=r"event \{\} at position 1"):
        learner.learn(["A", {}, "B"])
    assert len(learner) == 0
    trace = learner.learn([])
    assert (trace.errors, trace.correct, trace.sizes, trace.events) == (0, [], [], 0)
    assert learner.learn(["A"]).correct == []


@pytest.mark.parametrize("bad", [0, -1, None, 2.0])
def test_slearning_refuses_a_bad_m(bad):
    with pytest.raises(ValueError, match="max_length"):
        SLearning(max_length=bad)
