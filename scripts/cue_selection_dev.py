"""A development probe: could PSL choose its events from its own demonstrations?

The distance driven since the last turn as a ninth event element (``scripts/heading_cue_dev.py``
with ``CUE=travel``) doubled Task 3's clean success and lost Tasks 1 and 2 (docs/experiments.md,
2026-12-21 17:17). A learner may choose such a setting per behaviour only from its training data.
Here each encoding is scored by k-fold cross-validation over one task's paper-scale
demonstrations: PSL trained on the other folds predicts every action of the held-out ones from
the demonstrated history (its next-event prediction, the paper's Fig. 3 measure), over all
actions and over the actions where the teacher's key changed. The cue would be chosen where it
predicts better. Development seeds only; no rollout is played.

    PYTHONPATH=.:scripts python3 scripts/cue_selection_dev.py --sets 4 --folds 4
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("CUE", "travel")  # read by heading_cue_dev at import

import heading_cue_dev  # noqa: E402

from psl_gym.agents.encoding import EPISODE_START, EventEncoder, is_action_event  # noqa: E402
from psl_gym.agents.psl_agent import PSLAgent  # noqa: E402
from psl_gym.experiments import benchmark, protocol  # noqa: E402

ENCODINGS = {"plain": EventEncoder.episode_events, "travel": heading_cue_dev.episode_events}


def held_out_hits(train: list, test: list) -> tuple[int, int, int, int]:
    """(hits, actions, hits at key changes, key changes) of PSL trained on ``train``."""
    agent = PSLAgent()
    agent.fit(train)
    cap = agent._history_cap
    hits = total = change_hits = changes = 0
    for sequence in test:
        events = [EPISODE_START, *sequence]
        for k in range(1, len(events)):
            if not is_action_event(events[k]):
                continue
            right = agent.library.predict(events[max(0, k - cap) : k]) == events[k]
            hits, total = hits + right, total + 1
            if k >= 3 and events[k] != events[k - 2]:  # the key changed at this stage
                change_hits, changes = change_hits + right, changes + 1
    return hits, total, change_hits, changes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=4)
    parser.add_argument("--folds", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0, help="run seed")
    args = parser.parse_args()
    encoder = EventEncoder()
    for task in protocol.TASKS[:3]:
        count = protocol.PAPER_SCALE.demonstrations[task]
        for set_index in range(args.sets):
            seeds = protocol.demonstration_seeds(task, set_index, count, args.seed)
            demos = benchmark.demonstrations([(task, seeds)])
            row: dict[str, object] = {"task": task, "set": set_index}
            for name, encode in ENCODINGS.items():
                sequences = [
                    encode(encoder, episode.observations, episode.actions, speed)
                    for episode, speed in zip(demos.episodes, demos.max_speeds, strict=True)
                ]
                sums = [0, 0, 0, 0]
                for fold in range(args.folds):
                    test = sequences[fold :: args.folds]
                    train = [s for i, s in enumerate(sequences) if i % args.folds != fold]
                    sums = [a + b for a, b in zip(sums, held_out_hits(train, test), strict=True)]
                row[name] = round(sums[0] / sums[1], 4)
                row[f"{name}, key changes"] = round(sums[2] / max(sums[3], 1), 4)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
