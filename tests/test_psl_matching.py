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
