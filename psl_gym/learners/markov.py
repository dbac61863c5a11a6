"""First-order Markov model (1MM), the paper's reference learner in Sect. 4.2."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

from psl_gym.learners import codec
from psl_gym.learners.base import SequenceLearner
from psl_gym.learners.trace import LearnTrace, checked_events

_NOTHING = object()  # never equal to an event


class FirstOrderMarkov(SequenceLearner):
    """Transition counts ``e_t -> e_{t+1}``; predicts the most frequent successor.

    Ties go to the successor seen most recently. Model size = number of edges.

    >>> markov = FirstOrderMarkov()
    >>> trace = markov.learn("ABAC")
    >>> trace.correct, len(markov), markov.predict("A")
    ([False, False, False], 3, 'C')
    >>> markov.learn("AB").correct
    [False]
    """

    def __init__(self) -> None:
        # edges[e][successor] = [count, last time seen]; best[e] = its predicted successor
        self._edges: dict[Hashable, dict[Hashable, list[int]]] = {}
        self._best: dict[Hashable, Hashable] = {}
        self._size = 0
        self._clock = 0

    def __len__(self) -> int:
        return self._size

    def __repr__(self) -> str:
        return f"FirstOrderMarkov() with {len(self)} edges"

    def counts(self) -> dict[tuple[Hashable, Hashable], int]:
        """Every edge ``(e, successor)`` with its count."""
        return {
            (event, successor): count
            for event, successors in self._edges.items()
            for successor, (count, _) in successors.items()
        }

    def _count(self, previous: Hashable, event: Hashable, count: int, seen: int) -> None:
        """Set an edge; keeps ``_best`` right in O(1): only this edge's key changed, and it
        only grew (an edge is never weakened)."""
        successors = self._edges.setdefault(previous, {})
        if event not in successors:
            self._size += 1
        successors[event] = [count, seen]
        best = self._best.get(previous)
        if best is None or [count, seen] > successors[best]:
            self._best[previous] = event

    def learn(self, sequence: Sequence[Hashable]) -> LearnTrace:
        """Predict each event from the one before, then count the transition."""
        events = checked_events(sequence)
        correct: list[bool] = []
        sizes: list[int] = []
        edges, best = self._edges, self._best
        for t in range(1, len(events)):
            previous, event = events[t - 1], events[t]
            correct.append(best.get(previous, _NOTHING) == event)
            self._clock += 1
            edge = edges.get(previous, {}).get(event)
            self._count(previous, event, 1 if edge is None else edge[0] + 1, self._clock)
            sizes.append(self._size)
        return LearnTrace(correct=correct, sizes=sizes, events=len(events))

    def predict(self, history: Sequence[Hashable]) -> Hashable | None:
        """The most frequent successor of ``history[-1]``, or None."""
        if len(history) == 0:
            return None
        return self._best.get(checked_events([history[-1]])[0])

    def to_dict(self) -> dict[str, Any]:
        """Payload: ``edges`` rows ``[event, successor, count, last seen]`` (event indexes)."""
        table = codec.EventTable()
        rows = [
            [table(event), table(successor), count, seen]
            for event, successors in self._edges.items()
            for successor, (count, seen) in successors.items()
        ]
        return {
            "learner": "FirstOrderMarkov",
            "clock": self._clock,
            "events": table.events,
            "edges": rows,
        }

    @classmethod
    def from_dict(cls, payload: dict[str, Any]) -> FirstOrderMarkov:
        """The learner of a ``to_dict()`` payload; ``ValueError`` naming what is wrong."""
        cls._check_payload(payload)
        learner = cls()
        events = codec.decode_event_table(payload)
        for number, (event, successor, count, seen) in enumerate(
            codec.require_int_rows(payload.get("edges"), 4, "edges")
        ):
            where = f"edge {number}"
            source = codec.index_in(events, event, where)
            target = codec.index_in(events, successor, where)
            if count < 1:
                raise ValueError(f"{where} has count {count} < 1")
            if target in learner._edges.get(source, ()):
                raise ValueError(f"{where} repeats an edge")
            learner._count(source, target, count, seen)
        learner._clock = codec.require_clock(payload)
        return learner
