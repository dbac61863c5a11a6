"""Labelling a demonstration's stages with contexts: the labels with the least loss plus a cost
per switch (Viterbi), and the same where each context's segments may drive only so far (a
semi-Markov search). :meth:`psl_gym.agents.contexts.ContextAgent.segment` uses them.

>>> import numpy as np
>>> loss = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
>>> least_loss_labels(loss, switch_cost=0.5)
[0, 0, 1, 1]
>>> least_loss_labels(loss, switch_cost=3.0)  # a switch costs more than the loss it saves
[0, 0, 0, 0]

Context 0 explains every stage best, but its segments may drive 30 at most (10 a stage):

>>> loss = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.5]])
>>> least_loss_labels(loss, switch_cost=1.0)
[0, 0, 0, 0]
>>> bounded_least_loss_labels(loss, 1.0, moved=[10.0] * 4, bounds=[30.0, None])
[0, 0, 0, 1]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def least_loss_labels(loss: np.ndarray, switch_cost: float) -> list[int]:
    """The labels (one per row of ``loss``) with least loss plus ``switch_cost`` per switch."""
    count = loss.shape[1]
    cost = loss[0].copy()
    back = np.zeros(loss.shape, dtype=np.int64)
    for k in range(1, len(loss)):
        best = int(np.argmin(cost))
        switch = cost[best] + switch_cost
        back[k] = np.where(cost <= switch, np.arange(count), best)
        cost = np.minimum(cost, switch) + loss[k]
    labels = [int(np.argmin(cost))]
    for k in range(len(loss) - 1, 0, -1):
        labels.append(int(back[k, labels[-1]]))
    labels.reverse()
    return labels


def bounded_least_loss_labels(
    loss: np.ndarray, switch_cost: float, moved: Sequence[float], bounds: Sequence[float | None]
) -> list[int]:
    """:func:`least_loss_labels` where a segment of context c drives at most ``bounds[c]``
    (``moved``: each row's travel; None: no bound). A semi-Markov search over each segment's
    start: a few thousand stages and a handful of contexts, so plain loops over numpy rows
    suffice. Where no labelling keeps within the bounds (a stage drives farther than every
    bound), the unbounded labels, so that a demonstration is always segmented."""
    stages, count = loss.shape
    summed = np.vstack([np.zeros(count), np.cumsum(loss, axis=0)])  # summed[t]: rows < t
    driven = np.concatenate([[0.0], np.cumsum(moved)])
    best = np.full((stages + 1, count), math.inf)  # best[t, c]: rows < t, the last segment c
    start = np.zeros((stages + 1, count), dtype=np.int64)
    before = np.zeros((stages + 1, count), dtype=np.int64)  # the context before that segment
    for t in range(1, stages + 1):
        for c in range(count):
            first = 0
            if bounds[c] is not None:  # the earliest start within the bound (``driven`` rises)
                first = int(np.searchsorted(driven, driven[t] - bounds[c] - 1e-9, side="left"))
            if first >= t:
                continue
            entry = np.full(t - first, math.inf)
            entry_from = np.zeros(t - first, dtype=np.int64)
            if first == 0:
                entry[0] = 0.0
            lo = max(first, 1)
            if lo < t:
                others = best[lo:t].copy()
                others[:, c] = math.inf  # a segment ends where another context's begins
                entry_from[lo - first :] = np.argmin(others, axis=1)
                entry[lo - first :] = others.min(axis=1) + switch_cost
            total = entry + summed[t, c] - summed[first:t, c]
            pick = int(np.argmin(total))
            best[t, c], start[t, c] = total[pick], first + pick
            before[t, c] = entry_from[pick]
    if not np.isfinite(best[stages]).any():  # no labelling within the bounds
        return least_loss_labels(loss, switch_cost)
    labels: list[int] = []
    t, c = stages, int(np.argmin(best[stages]))
    while t > 0:
        s = int(start[t, c])
        labels[:0] = [c] * (t - s)
        t, c = s, int(before[t, c])
    return labels


__all__ = ["bounded_least_loss_labels", "least_loss_labels"]
