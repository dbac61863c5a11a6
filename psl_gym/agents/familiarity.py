"""Familiarity: how well a library, as a forward model, predicted the recent events.

Per stage the score is whether the library predicted the observation the robot saw after the
action it took (``evidence="events"``: averaged with whether it predicted that action from the
history before it); familiarity is the decaying average of the scores with time constant
``tau`` stages. With ``depth_cap``, a right prediction scores by the length of the body it
came from (``min(length, depth_cap) / depth_cap``): straight driving is predicted from one or
two events by every library, and only the library that has seen the behaviour predicts it from
a long stretch of it. The two-layer agent (:mod:`psl_gym.agents.contexts`) recognizes its
contexts by it; the PSL agent asks for help when its own (0/1 scores) drops
(:class:`psl_gym.agents.psl_agent.PSLAgent`).

>>> decayed(1.0, 0.0, tau=10.0)
0.9
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

from psl_gym.agents.encoding import Event

EVIDENCE = ("observations", "events")  # what familiarity scores: observations, or actions too

Value = TypeVar("Value", float, Any)  # a float, or a numpy array of one per library


def forward_score(
    library: Any,
    history: Sequence[Event],
    observation: Event,
    evidence: str = "observations",
    depth_cap: float | None = None,
) -> float:
    """1.0 where ``library`` predicted ``observation`` after ``history`` (which ends with the
    action taken), else 0.0; with ``"events"`` averaged with the same for that action. With
    ``depth_cap`` (events), a right prediction from a body of length d scores
    ``min(d, depth_cap) / depth_cap`` (``library`` needs PSL's ``match``)."""

    def one(before: Sequence[Event], event: Event) -> float:
        if depth_cap is None:
            return float(library.predict(before) == event)
        predicted, depth = library.match(before)
        return min(depth, depth_cap) / depth_cap if predicted == event else 0.0

    score = one(history, observation)
    if evidence == "events" and len(history) >= 2:
        score = (score + one(history[:-1], history[-1])) / 2
    return score


def decayed(old: Value, score: Value, tau: float) -> Value:
    """The decaying average after one more stage's ``score`` (time constant ``tau`` stages)."""
    rate = 1.0 / tau
    return (1 - rate) * old + rate * score


__all__ = ["EVIDENCE", "decayed", "forward_score"]
