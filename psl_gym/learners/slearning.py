"""S-Learning (Rohrer & Hulet 2006), the paper's Sect. 3.3 and 4.2 baseline.

No public code exists; this is one reading of the sources (docs/psl.md says which):

- Learning parses each sequence like LZ78. At the parse position, find the longest library
  pattern equal to the events that follow; increment its count N and make it the most recent;
  add that pattern extended by the event after it (unless the pattern already has the maximum
  length m); move the parse position to the end of the matched pattern, so the event that
  extended it starts the next phrase. An event never seen before becomes a pattern of its own.
  A parse step is taken as soon as the events it needs have been seen, so each prediction uses
  only the past. At the end of a sequence the last phrase is counted without an extension.
- Prediction (the PSL paper's Sect. 3.3): the beginning of each pattern is matched against the
  end of the history; the longest match wins (ties: higher N, then more recent) and the
  pattern's next element is predicted.
- Model size = number of patterns.

The patterns form a prefix trie (oldest event first); every node is a pattern, because a
pattern is only ever made by extending another. Each node keeps the best (N, recency) in its
subtree, so a prediction costs O(m²) at most, whatever the library size.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

from psl_gym.learners import codec
from psl_gym.learners.base import SequenceLearner
from psl_gym.learners.trace import LearnTrace, checked_events

DEFAULT_MAX_LENGTH = 20


_NOTHING = object()  # "nothing matches": never equal to an event, None included


class _Pattern:
    """A trie node = the pattern spelt by the path to it."""

    __slots__ = ("children", "count", "seen", "best", "best_next")

    def __init__(self, count: int = 0, seen: int = 0) -> None:
        self.children: dict[Hashable, _Pattern] | None = None
        self.count = count
        self.seen = seen
        self.best: tuple[int, int] = (0, 0)  # best (count, seen) strictly below this node
        self.best_next: Hashable = None  # the child leading to it


class SLearning(SequenceLearner):
    """S-Learning with maximum pattern length ``max_length`` (the paper's m).

    >>> s = SLearning(max_length=3)
    >>> trace = s.learn("ABABABAB")
    >>> sorted("".join(p) for p in s.patterns()), trace.errors
    (['A', 'AB', 'ABA', 'B', 'BA'], 4)
    >>> s.predict("ABA")
    'B'
    """

    def __init__(self, max_length: int = DEFAULT_MAX_LENGTH) -> None:
        if isinstance(max_length, bool) or not isinstance(max_length, int) or max_length < 1:
            raise ValueError(f"max_length (m) must be an integer >= 1, got {max_length!r}")
        self.max_length = max_length
        self._root = _Pattern()
        self._root.children = {}
        self._size = 0
        self._clock = 0

    def __len__(self) -> int:
        return self._size

    def __repr__(self) -> str:
        return f"SLearning(max_length={self.max_length}) with {len(self)} patterns"

    def patterns(self) -> dict[tuple, int]:
        """Every pattern with its count N."""
        found: dict[tuple, int] = {}
        stack = [((), self._root)]
        while stack:
            prefix, node = stack.pop()
            for event, child in (node.children or {}).items():
                found[(*prefix, event)] = child.count
                stack.append(((*prefix, event), child))
        return found

    # -- learning --------------------------------------------------------------------------

    def _touch(self, path: list[_Pattern], keys: list[Hashable]) -> None:
        """After ``path[-1]`` (reached from the root by ``keys``) changed: update the bests."""
        node = path[-1]
        score = (node.count, node.seen)
        parent = self._root
        for depth, key in enumerate(keys):
            if score > parent.best:
                parent.best, parent.best_next = score, key
            parent = path[depth]

    def _new(self, parent: _Pattern, event: Hashable) -> _Pattern:
        self._clock += 1
        if parent.children is None:
            parent.children = {}
        node = parent.children[event] = _Pattern(1, self._clock)
        self._size += 1
        return node

    def _parse(self, events: list, start: int, seen: int) -> int | None:
        """One parse step at ``start`` when ``events[:seen]`` suffice; the next parse position.

        ``seen == len(events)`` at the end of the sequence: no extension is needed then."""
        node, path, keys = self._root, [], []
        position = start
        while position < seen and node.children and len(path) < self.max_length:
            child = node.children.get(events[position])
            if child is None:
                break
            node = child
            path.append(node)
            keys.append(events[position])
            position += 1
        at_end = seen == len(events)
        if not path:  # an event never seen before
            self._touch([self._new(self._root, events[start])], [events[start]])
            return start + 1
        extendable = len(path) < self.max_length
        if extendable and position == seen and not at_end:
            return None  # the longest match may go on, or its extension is not seen yet
        self._clock += 1
        node.count += 1
        node.seen = self._clock
        self._touch(path, keys)
        if extendable and position < len(events):
            event = events[position]
            self._touch([*path, self._new(node, event)], [*keys, event])
        return position

    def learn(self, sequence: Sequence[Hashable]) -> LearnTrace:
        """Predict each event from the ones before, and parse as soon as possible."""
        events = checked_events(sequence)
        correct: list[bool] = []
        sizes: list[int] = []
        position = 0
        for t in range(len(events)):
            if t:
                correct.append(self._predict(events, t) == events[t])  # _NOTHING never is
            while position <= t:
                step = self._parse(events, position, t + 1)
                if step is None:
                    break
                position = step
            if t:
                sizes.append(self._size)
        while position < len(events):
            position = self._parse(events, position, len(events))
        if sizes:
            sizes[-1] = self._size
        return LearnTrace(correct=correct, sizes=sizes, events=len(events))

    # -- prediction ------------------------------------------------------------------------

    def _predict(self, history: Sequence[Hashable], end: int) -> Hashable:
        """The prediction after ``history[:end]``, or ``_NOTHING`` (a ``None`` event can be
        predicted, and must not count as right where nothing matched)."""
        root_children = self._root.children
        for length in range(min(end, self.max_length - 1), 0, -1):
            node = root_children.get(history[end - length])
            i = end - length + 1
            while node is not None and i < end:
                node = node.children.get(history[i]) if node.children else None
                i += 1
            if node is not None and node.children:
                return node.best_next
        return _NOTHING

    def predict(self, history: Sequence[Hashable]) -> Hashable | None:
        """The next element of the pattern whose beginning best matches the history's end."""
        try:
            predicted = self._predict(history, len(history))
            return None if predicted is _NOTHING else predicted
        except TypeError:
            checked_events(history)
            raise

    # -- files -----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Payload: ``patterns`` rows ``[parent, event, N, seen]``; pattern numbers from 1,
        0 is the empty pattern, a parent comes before its children, ``event`` indexes
        ``events``."""
        table = codec.EventTable()
        rows: list[list[int]] = []
        stack = [(self._root, 0)]
        while stack:
            node, number = stack.pop()
            for event, child in (node.children or {}).items():
                rows.append([number, table(event), child.count, child.seen])
                stack.append((child, len(rows)))
        return {
            "learner": "SLearning",
            "max_length": self.max_length,
            "clock": self._clock,
            "events": table.events,
            "patterns": rows,
        }

    def _restore_bests(
        self, nodes: list[_Pattern], parents: list[int], keys: list[Hashable]
    ) -> None:
        """Each pattern's ``best`` from its subtree, children first (a file lists parents
        first): what ``_touch`` for every pattern in file order gives, ties going to the first
        in the file, at one step per pattern, not one per pattern and depth."""
        below = [(0, 0, 0)] * len(nodes)  # best (count, seen, -number) strictly below
        for number in range(len(nodes) - 1, 0, -1):
            node, parent = nodes[number], parents[number]
            best = max((node.count, node.seen, -number), below[number])
            if best > below[parent]:
                below[parent] = best
                nodes[parent].best, nodes[parent].best_next = best[:2], keys[number]

    @classmethod
    def from_dict(cls, payload: dict[str, Any]) -> SLearning:
        """The learner of a ``to_dict()`` payload; ``ValueError`` naming what is wrong."""
        cls._check_payload(payload)
        learner = cls(payload.get("max_length"))
        events = codec.decode_event_table(payload)
        nodes, parents, keys, depths = [learner._root], [0], [None], [0]
        for number, (parent, event, count, seen) in enumerate(
            codec.require_int_rows(payload.get("patterns"), 4, "patterns")
        ):
            where = f"pattern {number + 1}"
            if not 0 <= parent <= number:
                raise ValueError(f"{where} has parent {parent}, which is not before it")
            if count < 1 or depths[parent] >= learner.max_length:
                raise ValueError(f"{where} has count {count} < 1 or is longer than max_length")
            key = codec.index_in(events, event, where)
            parent_node = nodes[parent]
            if parent_node.children is None:
                parent_node.children = {}
            if key in parent_node.children:
                raise ValueError(f"{where} repeats a pattern")
            node = parent_node.children[key] = _Pattern(count, seen)
            learner._size += 1
            nodes.append(node)
            parents.append(parent)
            keys.append(key)
            depths.append(depths[parent] + 1)
        learner._restore_bests(nodes, parents, keys)
        learner._clock = codec.require_clock(payload)
        return learner
