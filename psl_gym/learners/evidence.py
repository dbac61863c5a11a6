"""Testing a hypothesis learned on line against the sequences a library was trained on.

A correction learned in one pass (``PSL.learn(..., specific=True)``) is longer than the
hypothesis it corrects, so it wins by depth wherever its body recurs, even where the training
sequences did something else after that body many times: one pass never tests it against them,
a later pass of batch training would (``docs/psl.md``). :class:`Occurrences` says what followed
a body in the training sequences, from a table built once, and :func:`weigh` gives a new
hypothesis those counts, putting the head the sequences usually had beside it where that
differs. The table and the update work on PSL's trie, hence this module beside it (it reads the
library's internals).

>>> from psl_gym.learners.psl import PSL
>>> psl = PSL()
>>> _ = psl.learn("XABXABXAB")
>>> occurrences = Occurrences(psl, ["XABXABXAB"])
>>> size = len(psl)
>>> trace = psl.learn("YXAC", start=3, specific=True)  # a teacher did C after XA, once
>>> psl.predict("YXA")
'C'
>>> list(new_hypotheses(psl, "YXAC", 3, size, trace.sizes))
[(3, ('X', 'A'))]
>>> occurrences.counts(("X", "A"))
Counter({'B': 3})
>>> weigh(psl, 3, ("X", "A"), occurrences.counts(("X", "A"))), psl.predict("YXA")
('contradicted', 'B')
"""

from __future__ import annotations

from array import array
from collections import Counter
from collections.abc import Hashable, Iterator, Sequence

from psl_gym.learners.psl import PSL

OUTCOMES = ("novel", "agreed", "contradicted")  # what the training sequences said of a body


class Occurrences:
    """Where the bodies of ``library``'s hypotheses occurred in ``sequences``.

    The table lists every stage ``t`` under (node, the event before the node's body) for each
    node with hypotheses that the history before ``t`` matched, and under (root, the event
    before ``t``): one walk per stage, as a learning step's. A body's counts come from the
    places of its longest suffix whose node was indexed, filtered by the rest of the body; no
    entry there means the body never occurred (one lookup). Nodes made later are not indexed;
    their shorter suffixes give the same counts.
    """

    def __init__(self, library: PSL, sequences: Sequence[Sequence[Hashable]]) -> None:
        # lists (the lookup compares list slices); the caller's own lists are not copied
        self.sequences = [s if isinstance(s, list) else list(s) for s in sequences]
        if len(self.sequences) >= 2**31 or any(len(s) >= 2**32 for s in self.sequences):
            raise ValueError("an occurrence table holds at most 2**31 sequences of 2**32 events")
        self.library, self.size = library, len(self.sequences)  # what it was built for
        # (node, event before its body) -> places, each (sequence << 32) | t (as PSL's matching
        # places: typed arrays, since a Task 4 agent has a quarter of a million of them)
        self._table: dict[tuple, array] = {}
        root = library._root
        self._indexed = {root, *(node for _, node in library._walk() if node.hyps)}
        for index, events in enumerate(self.sequences):
            for t in range(1, len(events)):
                node, before = root, t - 1
                while node is not None and before >= 0:
                    if node.hyps or node is root:
                        key = (node, events[before])
                        places = self._table.get(key)
                        if places is None:
                            places = self._table[key] = array("q")
                        places.append((index << 32) | t)
                    if node.children is None:
                        break
                    node, before = node.children.get(events[before]), before - 1

    def __len__(self) -> int:
        """The places in the table."""
        return sum(len(places) for places in self._table.values())

    def counts(self, body: Sequence[Hashable]) -> Counter:
        """How often each event followed ``body`` in the sequences (the nodes of its suffixes
        are looked up in the library the table was built for, as it is now)."""
        root = self.library._root
        length, nodes, node = len(body), [root], root
        for event in reversed(body):  # nodes[k]: the node of body[-k:]
            node = (node.children or {}).get(event)
            if node is None:
                break
            nodes.append(node)
        for k in range(min(len(nodes) - 1, length - 1), -1, -1):
            if nodes[k] not in self._indexed:
                continue
            places = self._table.get((nodes[k], body[-k - 1]))
            if places is None:  # body[-k - 1:] never occurred
                return Counter()
            rest = list(body[: length - k - 1])
            counts: Counter = Counter()
            for place in places:
                events, t = self.sequences[place >> 32], place & 0xFFFFFFFF
                if t >= length and events[t - length : t - k - 1] == rest:
                    counts[events[t]] += 1
            return counts
        return Counter()


def new_hypotheses(
    library: PSL, sequence: Sequence[Hashable], start: int, size: int, sizes: Sequence[int]
) -> Iterator[tuple[int, tuple]]:
    """The hypotheses one ``learn(sequence, start)`` made, as ``(number, body)``, from the
    library's ``size`` before it and its trace's ``sizes`` (a learning step makes at most one)."""
    for k, after in enumerate(sizes):
        if after > size:
            t, number = start + k, after - 1
            yield number, tuple(sequence[t - library._lengths[number] : t])
        size = after


def weigh(library: PSL, number: int, body: Sequence[Hashable], counts: Counter) -> str:
    """Test hypothesis ``number`` (body ``body``, learned on line) against ``counts``, what
    followed ``body`` in the training sequences; returns one of ``OUTCOMES``.

    Where something else usually followed, that head joins the body's node with those counts
    (unless the node has it), and the hypothesis counts those occurrences too: it then wins
    only where the training sequences did not contradict it.
    """
    total = sum(counts.values())
    if not total:
        return "novel"
    head = library._heads[number]
    shown, shown_count = counts.most_common(1)[0]
    if counts.get(head, 0) >= shown_count:  # a tie with another event contradicts nothing
        return "agreed"
    node = library._root
    for event in reversed(body):
        node = node.children[event]
    if not any(library._heads[h] == shown for h in node.hyps):
        library._add(node, shown, len(body))
        library._hits[-1], library._misses[-1] = shown_count, total - shown_count
    library._hits[number] += counts.get(head, 0)
    library._misses[number] += total - counts.get(head, 0)
    return "contradicted"
