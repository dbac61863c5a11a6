"""PSL's ``confidence_update="matching"``: the paper's c = s(X, I) / s(X), counted exactly."""

from fractions import Fraction

from hypothesis import given
from hypothesis import strategies as st

from psl_gym.learners import PSL
from psl_gym.learners.psl import Hypothesis


def direct_count(hypothesis: Hypothesis, streams: list[list]) -> Fraction:
    """s(X, I) / s(X) over every position of every stream where the body X ends and an event
    follows: how often that event is the head I."""
    body, length = hypothesis.body, len(hypothesis.body)
    hits = total = 0
    for events in streams:
        for t in range(length, len(events)):
            if tuple(events[t - length : t]) == body:
                total += 1
                hits += events[t] == hypothesis.head
    return Fraction(hits, total)


def test_the_paper_example_counts_occurrences_before_the_hypothesis_existed():
    psl = PSL(confidence_update="matching")
    psl.learn("ABABABABACABAB")
    by_rule = {"".join(h.body) + "⇒" + h.head: h for h in psl.hypotheses()}
    assert Fraction(by_rule["A⇒C"].hits, by_rule["A⇒C"].hits + by_rule["A⇒C"].misses) == (
        Fraction(1, 7)
    )
    default = PSL()
    default.learn("ABABABABACABAB")
    a_to_c = next(h for h in default.hypotheses() if h.body == ("A",) and h.head == "C")
    assert (a_to_c.hits, a_to_c.misses) == (1, 1)  # the authors' hits/misses, from creation


streams = st.lists(st.lists(st.sampled_from("ABC"), max_size=30), min_size=1, max_size=4)


@given(streams, st.sampled_from([None, 1, 3]))
def test_every_confidence_equals_a_direct_count(batch, max_length):
    psl = PSL(max_length=max_length, confidence_update="matching")
    for sequence in batch:
        psl.learn(sequence)
    for hypothesis in psl.hypotheses():
        assert Fraction(hypothesis.hits, hypothesis.hits + hypothesis.misses) == (
            direct_count(hypothesis, batch)
        )


@given(streams)
def test_a_loaded_matching_library_goes_on_counting_exactly(batch):
    psl = PSL(confidence_update="matching")
    for sequence in batch[:-1]:
        psl.learn(sequence)
    loaded = PSL.from_dict(psl.to_dict())
    loaded.learn(batch[-1])
    for hypothesis in loaded.hypotheses():
        assert Fraction(hypothesis.hits, hypothesis.hits + hypothesis.misses) == (
            direct_count(hypothesis, batch)
        )


def test_a_library_learned_from_a_start_counts_on_exactly_after_a_round_trip():
    psl = PSL(confidence_update="matching")
    psl.learn("AAB")
    psl.learn("AAAA", start=3)  # AA is history: the body AA occurs once here (before the 4th A)
    loaded = PSL.from_dict(psl.to_dict())
    assert psl.to_dict()["starts"] == [1, 3]
    for library in (psl, loaded):
        library.learn("AAB")
    assert sorted(map(str, loaded.hypotheses())) == sorted(map(str, psl.hypotheses()))
    assert sorted(map(str, psl.hypotheses())) == [
        "AA⇒A (1,2)",
        "AA⇒B (2,1)",  # the copy loaded before the fix had (2,2): AA counted from event 1
        "A⇒A (3,2)",
        "A⇒B (2,3)",
    ]
    assert loaded.to_dict() == psl.to_dict()


def direct_count_from(hypothesis: Hypothesis, calls: list[tuple[list, int]]) -> Fraction:
    """:func:`direct_count` over the events each call learned: from its ``start`` on."""
    body, length = hypothesis.body, len(hypothesis.body)
    hits = total = 0
    for events, start in calls:
        for t in range(max(length, start), len(events)):
            if tuple(events[t - length : t]) == body:
                total += 1
                hits += events[t] == hypothesis.head
    return Fraction(hits, total)


calls = st.lists(
    st.tuples(st.lists(st.sampled_from("AB"), max_size=16), st.integers(1, 20)),
    min_size=2,
    max_size=5,
)


@given(calls, st.data())
def test_learning_from_starts_round_trips_and_goes_on_exactly(batch, data):
    kept, saved = PSL(confidence_update="matching"), PSL(confidence_update="matching")
    split = data.draw(st.integers(1, len(batch) - 1))
    for sequence, start in batch[:split]:
        kept.learn(sequence, start=start)
        saved.learn(sequence, start=start)
    saved = PSL.from_dict(saved.to_dict())
    assert saved.to_dict() == kept.to_dict()
    for sequence, start in batch[split:]:
        assert saved.learn(sequence, start=start) == kept.learn(sequence, start=start)
    assert saved.to_dict() == kept.to_dict()
    assert list(saved.hypotheses()) == list(kept.hypotheses())
    for hypothesis in saved.hypotheses():
        assert Fraction(hypothesis.hits, hypothesis.hits + hypothesis.misses) == (
            direct_count_from(hypothesis, batch)
        )


def test_a_file_without_starts_replays_every_call_from_event_1():
    """Files written before ``starts`` was stored: every call then learned from event 1."""
    psl = PSL(confidence_update="matching")
    for sequence in ("ABAB", "BBA", "ABBA"):
        psl.learn(sequence)
    payload = psl.to_dict()
    older = {key: value for key, value in payload.items() if key != "starts"}
    loaded = PSL.from_dict(older)
    assert loaded.to_dict() == payload
    for library in (psl, loaded):
        library.learn("BABB")
    assert loaded.to_dict() == psl.to_dict()
