"""Coaching with every on-line correction tested against the demonstrations (a development
prototype for issue 14; see docs/experiments.md, 2026-12-21 14:15).

After a takeover is learned as committed (``PSLAgent.learn_stages``), every hypothesis it made
is looked up in the agent's demonstrations. Where its body occurred there and the
demonstrations more often did something else next, the node also gets that demonstrated
action, with the demonstrations' counts, and the correction's hits and misses count those
occurrences too. A correction then wins only where the demonstrations did not contradict it.
The lookup scans the demonstrations, so a takeover costs far more than ``learn``: that is why
this is a prototype, not the agent's rule.

``--indexed`` finds the same counts without the scan: after training, one walk per
demonstrated stage lists, for every matched node with hypotheses, the stage under the event
before the node's body; a correction's counts then come from the places of the longest suffix
of its body with such an entry.

Runs ``scripts/coaching_dev.py`` (every other option is its own) with the prototype patched
in; ``--committed`` runs the committed rule for a comparison in the same session;
``--controllers`` uses the controllers' demonstrations and the sight coach of
``scripts/coaching_bench_dev.py``:

    PYTHONPATH=. python3 scripts/coaching_tested_dev.py --tasks KheperaLoad-v0 \\
        KheperaUnload-v0 --runs 8 --rollouts 10 --episodes 10 20 --workers 1
"""

from __future__ import annotations

import argparse
import collections
import sys
from collections.abc import Sequence

import coaching_dev

from psl_gym.agents import psl_agent
from psl_gym.learners.psl import PSL

TALLY: collections.Counter = collections.Counter()  # the corrections by their test (workers=1)


def counts_after(streams: Sequence[Sequence], body: tuple) -> collections.Counter:
    """How often each event followed ``body`` in ``streams`` (a scan: the prototype's cost)."""
    counts: collections.Counter = collections.Counter()
    length, last = len(body), body[-1]
    for stream in streams:
        for i in range(length, len(stream)):
            if stream[i - 1] == last and tuple(stream[i - length : i]) == body:
                counts[stream[i]] += 1
    return counts


def demonstrated_places(library: PSL, sequences: Sequence[Sequence]) -> dict:
    """``(node, event before its body) -> [(sequence, t)]``: every stage of ``sequences`` at
    which a node with hypotheses matched and that event came before it (one walk per stage)."""
    table: dict = collections.defaultdict(list)
    root = library._root.children
    for index, stream in enumerate(sequences):
        for t in range(1, len(stream)):
            node, depth = root.get(stream[t - 1]), 1
            while node is not None:
                if node.hyps and t - depth - 1 >= 0:
                    table[(node, stream[t - depth - 1])].append((index, t))
                if t - depth - 1 < 0 or node.children is None:
                    break
                node, depth = node.children.get(stream[t - depth - 1]), depth + 1
    return table


def counts_indexed(
    library: PSL, table: dict, streams: Sequence[Sequence], body: tuple
) -> collections.Counter:
    """:func:`counts_after` from ``table``: the places of the longest suffix of ``body`` with
    an entry, those where the rest of ``body`` came before too (as many as that suffix's)."""
    node, nodes = library._root, [None]
    for event in reversed(body):  # nodes[k]: the node of body[-k:] (a correction's node exists)
        node = node.children[event]
        nodes.append(node)
    length = len(body)
    for k in range(length - 1, 0, -1):
        places = table.get((nodes[k], body[-k - 1]))
        if places is None:
            continue
        rest = body[: length - k - 1]
        counts: collections.Counter = collections.Counter()
        for index, t in places:
            stream = streams[index]
            if t >= length and tuple(stream[t - length : t - k - 1]) == rest:
                counts[stream[t]] += 1
        return counts
    return collections.Counter()


def install(indexed: bool = False) -> None:
    """Patch the agent to keep its demonstrations and test each correction against them
    (``indexed``: by counts made once after training, not by a scan)."""
    fit, learn_stages, add_specific = (
        psl_agent.PSLAgent.fit,
        psl_agent.PSLAgent.learn_stages,
        PSL._add_specific,
    )

    def fit_keeping(self, sequences, **options):
        sequences = [psl_agent._started(sequence) for sequence in sequences]
        self._demonstrations = sequences
        passes = fit(self, sequences, **options)
        if indexed:
            self._places = demonstrated_places(self.library, sequences)
        return passes

    def add_specific_noting(self, path, events, t):
        before = len(self._heads)
        add_specific(self, path, events, t)
        made = getattr(self, "_made", None)
        if made is not None:
            for h in range(before, len(self._heads)):
                made.append((h, tuple(events[t - self._lengths[h] : t])))

    def learn_stages_tested(self, context, events):
        library = self.library
        library._made = []
        trace = learn_stages(self, context, events)
        made, library._made = library._made, None
        for h, body in made:
            if indexed:
                counts = counts_indexed(library, self._places, self._demonstrations, body)
            else:
                counts = counts_after(self._demonstrations, body)
            total = sum(counts.values())
            head = library._heads[h]
            shown, shown_count = counts.most_common(1)[0] if total else (None, 0)
            TALLY["novel" if not total else "agrees" if shown == head else "contradicted"] += 1
            if not total or shown == head:
                continue
            node = library._root
            for event in reversed(body):
                node = node.children[event]
            if not any(library._heads[x] == shown for x in node.hyps):
                library._add(node, shown, len(body))
                library._hits[-1], library._misses[-1] = shown_count, total - shown_count
            library._hits[h] += counts.get(head, 0)
            library._misses[h] += total - counts.get(head, 0)
        return trace

    psl_agent.PSLAgent.fit = fit_keeping
    psl_agent.PSLAgent.learn_stages = learn_stages_tested
    PSL._add_specific = add_specific_noting


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], epilog="Every other option: coaching_dev.py's."
    )
    parser.add_argument("--committed", action="store_true", help="the committed rule")
    parser.add_argument("--indexed", action="store_true", help="counts made after training")
    parser.add_argument(
        "--controllers", action="store_true", help="coaching_bench_dev.py's teacher and coach"
    )
    args, rest = parser.parse_known_args()
    if not args.committed:
        install(indexed=args.indexed)
    if args.controllers:
        import coaching_bench_dev

        from psl_gym.experiments import coaching_study

        coaching_study.ScriptedCoach = coaching_bench_dev.SightCoach
        coaching_study._Teacher = coaching_bench_dev.ControllerDemonstrations
    sys.argv = [sys.argv[0], *rest]
    coaching_dev.main()
    if TALLY:
        print("corrections tested (jobs in this process):", dict(TALLY))


if __name__ == "__main__":
    main()
