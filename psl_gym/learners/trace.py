"""What one learning pass reports, shared by all learners."""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field


@dataclass
class LearnTrace:
    """The result of ``learner.learn(sequence)``.

    Every event after the first is predicted from the events before it (in the same sequence)
    before the learner sees it, so a pass over ``n`` events makes ``n - 1`` predictions;
    "no prediction" counts as wrong. ``correct[k]`` and ``sizes[k]`` belong to event ``k + 1``:
    whether it was predicted correctly, and the model size after learning from it.

    >>> trace = LearnTrace(correct=[False, True, True], sizes=[1, 1, 1], events=4)
    >>> trace.errors, trace.predictions, round(trace.accuracy, 3)
    (1, 3, 0.667)
    """

    correct: list[bool] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)
    events: int = 0
    errors: int = -1

    def __post_init__(self) -> None:
        if self.errors < 0:
            self.errors = self.correct.count(False)

    @property
    def predictions(self) -> int:
        """Number of predicted events: ``events - 1`` for a non-empty sequence."""
        return len(self.correct)

    @property
    def accuracy(self) -> float:
        """Fraction of predictions that were right (1.0 when nothing was predicted)."""
        return 1.0 - self.errors / self.predictions if self.correct else 1.0


@dataclass(frozen=True)
class PassResult:
    """One pass of ``train_until`` over all its sequences (each its own history)."""

    pass_index: int
    events: int
    predictions: int
    errors: int
    size: int

    @property
    def accuracy(self) -> float:
        return 1.0 - self.errors / self.predictions if self.predictions else 1.0


def checked_events(sequence: Sequence[Hashable]) -> list[Hashable]:
    """The sequence as a list, refusing an unhashable event before anything is learned.

    >>> checked_events("AB")
    ['A', 'B']
    >>> checked_events([1, [2]])
    Traceback (most recent call last):
    ...
    TypeError: event [2] at position 1 is not hashable (events must be hashable, e.g. tuples)
    >>> checked_events([1.0, float("nan")])
    Traceback (most recent call last):
    ...
    ValueError: event nan at position 1 is not equal to itself
    """
    events = list(sequence)
    for position, event in enumerate(events):
        try:
            hash(event)
        except TypeError:
            raise TypeError(
                f"event {event!r} at position {position} is not hashable "
                "(events must be hashable, e.g. tuples)"
            ) from None
        if event != event:  # NaN: found by identity, never equal, so never learned as seen
            raise ValueError(f"event {event!r} at position {position} is not equal to itself")
    return events
