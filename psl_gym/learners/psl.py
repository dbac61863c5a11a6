"""Predictive Sequence Learning (the paper's Sect. 3, as docs/psl.md settles its open points).

The library is a trie of contexts keyed by the most recent event first: the node reached from
the root by ``e_t, e_{t-1}, ...`` stands for the body ``(..., e_{t-1}, e_t)`` and holds the
hypotheses with that body (one per head). The matching set of a history is every hypothesis
on the path from the root along the history read backwards, so a learning step or a prediction
costs O(length of the longest match), whatever the size of the library. No maintained package
implements PSL, hence this one.

Per hypothesis the learner keeps its head in a list and its hits, misses and last-update stamp
in typed arrays (indexed by the hypothesis number), which keeps a large library compact.
"""

from __future__ import annotations

from array import array
from collections.abc import Hashable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from psl_gym.learners import codec
from psl_gym.learners.base import SequenceLearner
from psl_gym.learners.trace import LearnTrace, PassResult, checked_events

CONFIDENCE_UPDATES = ("authors", "matching")

TARGET_ACCURACY = 0.98  # the paper trained "until it could predict about 98%" of the data
MAX_PASSES = 50  # a pass limit, for data that never reaches the target
# matching files: the body occurrences loading may record (8 bytes each, about 130 MB). Training
# 50 passes over a Task 4-size stream (26 500 events) records about 8 million; a file can ask
# for any number (one sequence replayed again and again), so beyond this it is refused.
MAX_REPLAYED_PLACES = 2**24


@dataclass(frozen=True, slots=True)
class Hypothesis:
    """``body ⇒ head``: after the events ``body`` (oldest first), ``head`` comes next."""

    body: tuple
    head: Hashable
    hits: int
    misses: int
    updated: int = 0  # the learner's clock at the last update (creation counts)

    @property
    def confidence(self) -> float:
        return self.hits / (self.hits + self.misses)

    def __str__(self) -> str:
        return f"{''.join(map(str, self.body))}⇒{self.head} ({self.hits},{self.misses})"


class _Node:
    """One context of the trie: ``children`` by the event before it, hypothesis numbers, and
    (``confidence_update="matching"`` only) where its body occurred in the training stream."""

    __slots__ = ("children", "hyps", "places")

    def __init__(self) -> None:
        self.children: dict[Hashable, _Node] | None = None
        self.hyps: list[int] = []
        self.places: array | None = None  # matching: (sequence << 32) | t, body ends at t - 1

    def child(self, event: Hashable) -> _Node:
        """The child for ``event``, created when missing."""
        if self.children is None:
            self.children = {}
        node = self.children.get(event)
        if node is None:
            node = self.children[event] = _Node()
        return node


class PSL(SequenceLearner):
    """Predictive Sequence Learning: a library of hypotheses ``body ⇒ head``.

    ``confidence_update="authors"`` (default) changes only the selected hypothesis' counts, as
    the authors' implementation does; ``"matching"`` is the paper's c = s(X, I) / s(X) exactly:
    a hypothesis ``X⇒I`` counts every occurrence of its body ``X`` in the training stream (every
    sequence learned so far, each its own history), also those before it was created. For that
    the learner keeps the sequences it learned and, per node, where its body occurred (memory
    grows with the events learned, passes included); its file keeps them, with where each
    ``learn`` began, so a loaded library goes on counting exactly (loading replays them, up to
    ``MAX_REPLAYED_PLACES`` occurrences). ``max_length`` bounds the body length
    (default: unbounded, the paper's "parameter-free"). Selection, in learning and prediction:
    the longest match, then the most confident, then the most recently updated.

    >>> psl = PSL()
    >>> psl.learn("ABCCABCCABCC").errors
    5
    >>> sorted(str(h) for h in psl.hypotheses())
    ['A⇒B (3,0)', 'BC⇒C (2,0)', 'B⇒C (3,0)', 'C⇒A (2,1)', 'C⇒C (1,1)']
    >>> psl.predict("ABC"), psl.predict_sequence("AB", 4)
    ('C', ['C', 'C', 'A', 'B'])
    """

    def __init__(self, max_length: int | None = None, confidence_update: str = "authors") -> None:
        if max_length is not None and (
            isinstance(max_length, bool) or not isinstance(max_length, int) or max_length < 1
        ):
            raise ValueError(f"max_length must be an integer >= 1 or None, got {max_length!r}")
        if confidence_update not in CONFIDENCE_UPDATES:
            raise ValueError(
                f"confidence_update must be one of {CONFIDENCE_UPDATES}, got {confidence_update!r}"
            )
        self.max_length = max_length
        self.confidence_update = confidence_update
        self._root = _Node()
        self._root.children = {}
        self._heads: list[Hashable] = []
        self._hits = array("q")
        self._misses = array("q")
        self._stamps = array("q")  # clock value of the last update
        self._lengths = array("l")
        self._clock = 0
        self._length_sum = 0
        self._longest = 0
        self._streams: list[list] = []  # matching: the sequences learned, in order
        self._starts: list[int] = []  # matching: each one's first event learned (``start``)
        self._places_after: dict[Hashable, array] = {}  # matching: places of each 1-event body

    def __len__(self) -> int:
        return len(self._heads)

    def __repr__(self) -> str:
        return (
            f"PSL(max_length={self.max_length!r}, "
            f"confidence_update={self.confidence_update!r}) with {len(self)} hypotheses"
        )

    # -- selection -------------------------------------------------------------------------

    def _select(self, hyps: list[int]) -> int:
        """The most confident of one node's hypotheses, the most recently updated on ties."""
        best = hyps[0]
        if len(hyps) == 1:
            return best
        hits, misses, stamps = self._hits, self._misses, self._stamps
        best_hits = hits[best]
        best_total = best_hits + misses[best]
        for h in hyps[1:]:
            h_hits = hits[h]
            h_total = h_hits + misses[h]
            # h_hits / h_total vs best_hits / best_total, exactly
            left, right = h_hits * best_total, best_hits * h_total
            if left > right or (left == right and stamps[h] > stamps[best]):
                best, best_hits, best_total = h, h_hits, h_total
        return best

    def _deepest(self, history: Sequence[Hashable], end: int) -> tuple[_Node | None, int]:
        """The deepest node with hypotheses matching ``history[:end]``, and its depth."""
        node = self._root.children.get(history[end - 1])
        best, best_depth, depth, i = None, 0, 1, end - 2
        while node is not None:
            if node.hyps:
                best, best_depth = node, depth
            if i < 0 or node.children is None:
                break
            node = node.children.get(history[i])
            depth += 1
            i -= 1
        return best, best_depth

    def _path(self, history: Sequence[Hashable], end: int, depth: int) -> list[_Node]:
        """The nodes matching ``history[:end]`` at depths 1..depth (they exist)."""
        node = self._root
        path = []
        for i in range(end - 1, end - 1 - depth, -1):
            node = node.children[history[i]]
            path.append(node)
        return path

    # -- learning --------------------------------------------------------------------------

    def _add(self, node: _Node, head: Hashable, length: int) -> None:
        self._clock += 1
        node.hyps.append(len(self._heads))
        self._heads.append(head)
        self._hits.append(1)
        self._misses.append(0)
        self._stamps.append(self._clock)
        self._lengths.append(length)
        self._length_sum += length
        if length > self._longest:
            self._longest = length

    def _add_longer(self, path: list[_Node], events: list, t: int) -> None:
        """After a wrong prediction of ``events[t]``: one element longer than h_c."""
        event = events[t]
        heads = self._heads
        for depth in range(len(path), 0, -1):
            if any(heads[h] == event for h in path[depth - 1].hyps):
                break
        else:
            if self.confidence_update == "matching":
                self._add_counted(path[0], event, 1, events, t)
            else:
                self._add(path[0], event, 1)  # no h_c: (e_t) ⇒ e_{t+1}
            return
        length = depth + 1
        if length > t or (self.max_length is not None and length > self.max_length):
            return  # the history is too short, or the body would be too long
        node = path[depth - 1].child(events[t - length])
        if self.confidence_update == "matching":
            self._add_counted(node, event, length, events, t)
        else:
            self._add(node, event, length)

    def _add_specific(self, path: list[_Node], events: list, t: int) -> None:
        """After a wrong prediction of ``events[t]`` from the deepest match ``path[-1]``: one
        element longer than it (``_add_longer`` where the history or the bound is too short)."""
        length = len(path) + 1
        if length > t or (self.max_length is not None and length > self.max_length):
            self._add_longer(path, events, t)
            return
        self._add(path[-1].child(events[t - length]), events[t], length)

    def learn(
        self, sequence: Sequence[Hashable], start: int = 1, *, specific: bool = False
    ) -> LearnTrace:
        """Learn from one sequence (its history starts empty); the library persists.

        ``start``: the first event learned; the events before it are history only (neither
        predicted nor counted), e.g. what an agent did itself before a teacher took over.
        ``specific``: a wrong prediction makes the new hypothesis one event longer than the one
        that was wrong, not than the longest right one, so it applies only where that longer
        history recurs (``confidence_update="authors"`` only). Learning a takeover in one pass
        needs this: an event after which the demonstrations always did one thing has only a
        short hypothesis, and a takeover elsewhere after the same event would otherwise put a
        short rival beside it that wins wherever the event comes.
        """
        events = checked_events(sequence)
        if isinstance(start, bool) or not isinstance(start, int) or start < 1:
            raise ValueError(f"start must be a whole number >= 1, got {start!r}")
        if self.confidence_update == "matching":
            if specific:
                raise ValueError("specific learning needs confidence_update='authors'")
            return self._learn_matching(events, start)
        correct: list[bool] = []
        sizes: list[int] = []
        add_correct, add_size = correct.append, sizes.append
        heads, hits, misses, stamps = self._heads, self._hits, self._misses, self._stamps
        root_children = self._root.children
        select = self._select
        clock, size = self._clock, len(heads)
        for t in range(start, len(events)):
            # the walk of _deepest, inlined: this loop is the hot path
            i = t - 1
            node = root_children.get(events[i])
            best = None
            while node is not None:
                if node.hyps:
                    best, best_i = node, i
                i -= 1
                if i < 0:
                    break
                children = node.children
                if children is None:
                    break
                node = children.get(events[i])
            event = events[t]
            if best is None:  # nothing matches: (e_t) ⇒ e_{t+1}
                self._clock = clock
                self._add(self._root.child(events[t - 1]), event, 1)
                clock, size = self._clock, size + 1
                add_correct(False)
            else:
                hyps = best.hyps
                h = hyps[0] if len(hyps) == 1 else select(hyps)
                clock += 1
                stamps[h] = clock
                if heads[h] == event:
                    hits[h] += 1
                    add_correct(True)
                else:
                    misses[h] += 1
                    self._clock = clock
                    path = self._path(events, t, t - best_i)
                    if specific:
                        self._add_specific(path, events, t)
                    else:
                        self._add_longer(path, events, t)
                    clock, size = self._clock, len(heads)
                    add_correct(False)
            add_size(size)
        self._clock = clock
        return LearnTrace(correct=correct, sizes=sizes, events=_learned_events(events, start))

    def _learn_matching(self, events: list, start: int = 1) -> LearnTrace:
        """``learn`` with every matching hypothesis counting its body's occurrence, and a new
        hypothesis counting the occurrences of its body before it was made."""
        correct: list[bool] = []
        sizes: list[int] = []
        heads, hits, misses, stamps = self._heads, self._hits, self._misses, self._stamps
        sequence = len(self._streams)
        self._streams.append(events)
        self._starts.append(min(start, max(len(events), 1)))  # any later start learns nothing
        if len(events) > 1 and sequence >= 2**31:
            raise ValueError("a matching library learns at most 2**31 sequences")
        for t in range(start, len(events)):
            event, place = events[t], (sequence << 32) | t
            self._places_after.setdefault(events[t - 1], array("q")).append(place)
            path = self._matched_path(events, t)
            for node in path[1:]:  # depth 1 reads _places_after
                if node.places is None:  # a node read from a file: counts from now on
                    node.places = array("q")
                node.places.append(place)
            best_depth = 0
            for depth, node in enumerate(path, start=1):
                if node.hyps:
                    best_depth = depth
            if best_depth == 0:
                self._add_counted(self._root.child(events[t - 1]), event, 1, events, t)
                correct.append(False)
                sizes.append(len(heads))
                continue
            right = heads[self._select(path[best_depth - 1].hyps)] == event
            for node in path[:best_depth]:  # shortest first, each node's hypotheses in order
                for h in node.hyps:
                    self._clock += 1
                    stamps[h] = self._clock
                    if heads[h] == event:
                        hits[h] += 1
                    else:
                        misses[h] += 1
            if not right:
                self._add_longer(path[:best_depth], events, t)
            correct.append(right)
            sizes.append(len(heads))
        return LearnTrace(correct=correct, sizes=sizes, events=_learned_events(events, start))

    def _matched_path(self, history: Sequence[Hashable], end: int) -> list[_Node]:
        """Every node matching ``history[:end]``, depth 1 first, hypotheses or not."""
        path = []
        node = self._root.children.get(history[end - 1])
        i = end - 2
        while node is not None:
            path.append(node)
            if i < 0 or node.children is None:
                break
            node = node.children.get(history[i])
            i -= 1
        return path

    def _add_counted(self, node: _Node, head: Hashable, length: int, events: list, t: int) -> None:
        """``_add`` with the counts of every past occurrence of the body (matching only)."""
        if length == 1:
            places = self._places_after[events[t - 1]]
        else:
            if node.places is None:
                node.places = self._places_of_new(node, events, t, length)
            places = node.places
        streams = self._streams
        right = sum(1 for p in places if streams[p >> 32][p & 0xFFFFFFFF] == head)
        self._add(node, head, length)
        self._hits[-1], self._misses[-1] = right, len(places) - right

    def _places_of_new(self, node: _Node, events: list, t: int, length: int) -> array:
        """Where a new node's body (``events[t - length:t]``) occurred: its parent's places
        whose event ``length`` before the next one is the node's."""
        parent = self._root
        for i in range(t - 1, t - length, -1):
            parent = parent.children[events[i]]
        parent_places = (
            self._places_after[events[t - 1]] if length == 2 else parent.places or array("q")
        )
        older, streams = events[t - length], self._streams
        places = array("q")
        for p in parent_places:
            at = (p & 0xFFFFFFFF) - length
            if at >= 0 and streams[p >> 32][at] == older:
                places.append(p)
        return places

    def train_until(
        self,
        sequences: Iterable[Sequence[Hashable]],
        target_accuracy: float = TARGET_ACCURACY,
        max_passes: int = MAX_PASSES,
    ) -> list[PassResult]:
        """Pass over all ``sequences`` (each its own history) until a pass is accurate enough.

        The paper trained "until it could predict about 98% of the demonstrated data
        correctly". Returns one result per pass; the last one reached the target unless
        ``max_passes`` ran out.

        >>> [(r.errors, r.predictions) for r in PSL().train_until(["ABAB", "ABAB"])]
        [(2, 6), (0, 6)]
        """
        if max_passes < 1:
            raise ValueError(f"max_passes must be >= 1, got {max_passes!r}")
        sequences = [checked_events(sequence) for sequence in sequences]
        results: list[PassResult] = []
        for pass_index in range(max_passes):
            traces = [self.learn(sequence) for sequence in sequences]
            result = PassResult(
                pass_index=pass_index,
                events=sum(trace.events for trace in traces),
                predictions=sum(trace.predictions for trace in traces),
                errors=sum(trace.errors for trace in traces),
                size=len(self),
            )
            results.append(result)
            if result.accuracy >= target_accuracy:
                break
        return results

    # -- prediction ------------------------------------------------------------------------

    def predict(self, history: Sequence[Hashable]) -> Hashable | None:
        """The next event after ``history`` (oldest first), or None when nothing matches."""
        return self.match(history)[0]

    def match(self, history: Sequence[Hashable]) -> tuple[Hashable | None, int]:
        """:meth:`predict`'s event and the length of the body it came from (``(None, 0)`` when
        nothing matches): how much of the history the prediction rests on."""
        if len(history) == 0:
            return None, 0
        try:
            best, depth = self._deepest(history, len(history))
        except TypeError:
            checked_events(history)  # names the unhashable event
            raise
        return (None, 0) if best is None else (self._heads[self._select(best.hyps)], depth)

    # -- inspection ------------------------------------------------------------------------

    def _walk(self) -> Iterator[tuple[tuple, _Node]]:
        """Every node with its body (oldest first), parents before children."""
        stack = [((event,), node) for event, node in self._root.children.items()]
        stack.reverse()
        while stack:
            body, node = stack.pop()
            yield body, node
            if node.children:
                children = [((event, *body), child) for event, child in node.children.items()]
                stack.extend(reversed(children))

    def hypotheses(self) -> Iterator[Hypothesis]:
        """Every hypothesis of the library (in trie order)."""
        for body, node in self._walk():
            for h in node.hyps:
                yield Hypothesis(
                    body, self._heads[h], self._hits[h], self._misses[h], self._stamps[h]
                )

    def stats(self) -> dict[str, float]:
        """``size``, ``mean_length`` and ``max_length`` of the hypotheses (bodies)."""
        size = len(self)
        return {
            "size": size,
            "mean_length": self._length_sum / size if size else 0.0,
            "max_length": self._longest,
        }

    # -- files -----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able payload; ``ValueError`` naming an event that cannot be stored.

        ``nodes``: rows ``[parent, event]`` (node numbers from 1; 0 is the root; a parent comes
        before its children; ``event`` indexes ``events``: the event before the parent's body).
        ``hypotheses``: rows ``[node, head, hits, misses, updated]``. ``matching`` only:
        ``sequences`` (each distinct sequence learned, as event indices), ``stream`` (which
        one each ``learn`` call read, in order) and ``starts`` (each call's ``start``; a file
        without them means 1), so a loaded library goes on counting exactly.
        """
        table = codec.EventTable()
        nodes: list[list[int]] = []
        rows: list[list[int]] = []
        stack = [(self._root, 0)]
        while stack:
            node, number = stack.pop()
            for h in node.hyps:
                rows.append(
                    [number, table(self._heads[h]), self._hits[h], self._misses[h], self._stamps[h]]
                )
            for event, child in (node.children or {}).items():
                nodes.append([number, table(event)])
                stack.append((child, len(nodes)))
        payload = {
            "learner": "PSL",
            "max_length": self.max_length,
            "confidence_update": self.confidence_update,
            "clock": self._clock,
            "events": table.events,
            "nodes": nodes,
            "hypotheses": rows,
        }
        if self.confidence_update == "matching":
            distinct: dict[tuple, int] = {}
            stream = [distinct.setdefault(tuple(events), len(distinct)) for events in self._streams]
            payload["sequences"] = [[table(event) for event in events] for events in distinct]
            payload["stream"] = stream
            payload["starts"] = list(self._starts)
        return payload

    @classmethod
    def from_dict(cls, payload: dict[str, Any]) -> PSL:
        """The learner of a ``to_dict()`` payload; ``ValueError`` naming what is wrong."""
        cls._check_payload(payload)
        learner = cls(payload.get("max_length"), payload.get("confidence_update", "authors"))
        events = codec.decode_event_table(payload)
        nodes = [learner._root]
        depths = [0]
        for number, (parent, event) in enumerate(
            codec.require_int_rows(payload.get("nodes"), 2, "nodes")
        ):
            if not 0 <= parent <= number:
                raise ValueError(f"node {number + 1} has parent {parent}, which is not before it")
            key = codec.index_in(events, event, f"node {number + 1}")
            parent_node = nodes[parent]
            if parent_node.children and key in parent_node.children:
                raise ValueError(f"node {number + 1} repeats a child of node {parent}")
            nodes.append(parent_node.child(key))
            depths.append(depths[parent] + 1)
        # (node, head) pairs seen: a repeated head is refused in constant time
        heads: set[tuple[int, Hashable]] = set()
        for number, (node, head, hits, misses, stamp) in enumerate(
            codec.require_int_rows(payload.get("hypotheses"), 5, "hypotheses")
        ):
            where = f"hypothesis {number}"
            target = codec.index_in(nodes, node, where)
            if node == 0:
                raise ValueError(f"{where} has an empty body (node 0 is the root)")
            head_event = codec.index_in(events, head, where)
            if learner.max_length is not None and depths[node] > learner.max_length:
                raise ValueError(f"{where} is longer than max_length={learner.max_length}")
            if hits < 0 or misses < 0 or hits + misses < 1:
                raise ValueError(f"{where} has impossible counts hits={hits}, misses={misses}")
            if (node, head_event) in heads:
                raise ValueError(f"{where} repeats the head of another hypothesis of its body")
            heads.add((node, head_event))
            learner._add(target, head_event, depths[node])
            learner._hits[-1], learner._misses[-1], learner._stamps[-1] = hits, misses, stamp
        clock = codec.require_clock(payload)
        learner._clock = max([clock, *learner._stamps])
        if learner.confidence_update == "matching" and "stream" in payload:
            learner._restore_places(payload, events)
        return learner

    def _restore_places(self, payload: dict[str, Any], events: list) -> None:
        """The matching counts' memory from a payload's ``sequences``, ``stream`` and
        ``starts``, replaying each call from its ``start`` as ``learn`` recorded it. The
        occurrences are counted first (each sequence once, not once per call), so a file
        asking for more than ``MAX_REPLAYED_PLACES`` is refused having recorded none."""
        rows = payload.get("sequences")
        if not isinstance(rows, list) or not all(isinstance(row, list) for row in rows):
            raise ValueError("matching 'sequences' must be a list of lists of event indices")
        sequences = [
            [codec.index_in(events, codec.require(e, int, "an event index"), "sequence") for e in r]
            for r in rows
        ]
        order = codec.require(payload["stream"], list, "'stream' must be a list")
        starts = codec.require(
            payload.get("starts", [1] * len(order)), list, "'starts' must be a list"
        )
        if len(starts) != len(order):
            raise ValueError(f"'starts' has {len(starts)} entries for {len(order)} in 'stream'")
        calls: list[tuple[int, int]] = []  # (sequence number, start) of each learn call
        lowest: dict[int, int] = {}  # sequence number -> the lowest start it is replayed from
        for number, start in zip(order, starts, strict=True):
            where = codec.require(number, int, "'stream' must hold sequence numbers")
            sequence = codec.index_in(sequences, where, "stream")
            start = codec.require(start, int, "'starts' must hold whole numbers")
            if not 1 <= start <= max(len(sequence), 1):
                raise ValueError(f"start {start} is outside 1..{max(len(sequence), 1)}")
            calls.append((where, start))
            lowest[where] = min(start, lowest.get(where, start))
        budget = MAX_REPLAYED_PLACES
        costs: dict[int, list[int]] = {}  # sequence number -> its _replay_costs
        for where, start in lowest.items():  # each is replayed once from there at least
            costs[where] = self._replay_costs(sequences[where], start, budget)
            budget -= costs[where][start]
            if budget < 0:
                break
        if budget < 0 or sum(costs[where][start] for where, start in calls) > MAX_REPLAYED_PLACES:
            raise ValueError(
                f"'stream' replays more than {MAX_REPLAYED_PLACES} body occurrences"
                " (MAX_REPLAYED_PLACES)"
            )
        for where, start in calls:
            sequence = sequences[where]
            index = len(self._streams)
            self._streams.append(sequence)
            self._starts.append(start)
            for t in range(start, len(sequence)):
                place = (index << 32) | t
                self._places_after.setdefault(sequence[t - 1], array("q")).append(place)
                for node in self._matched_path(sequence, t)[1:]:
                    if node.places is None:
                        node.places = array("q")
                    node.places.append(place)

    def _replay_costs(self, sequence: list, lowest: int, budget: int) -> list[int]:
        """``costs[t]``: the body occurrences replaying ``sequence`` from event ``t`` records
        (one for the event before each event, one per deeper node matched), for ``t >=
        lowest``. Counted from the end only while they are within ``budget`` (``budget + 1``
        stands for more), so a hostile sequence costs at most that many steps."""
        costs = [budget + 1] * max(len(sequence), 1) + [0]
        total = 0
        for t in range(len(sequence) - 1, lowest - 1, -1):
            total += max(len(self._matched_path(sequence, t)), 1)
            if total > budget:
                break
            costs[t] = total
        return costs


def _learned_events(events: list, start: int) -> int:
    """The events of a trace: those learned and the one before them (the history's end)."""
    return len(events) - start + 1 if len(events) > start else min(len(events), 1)
