"""A development probe, not the agent's rule: PSL that keeps a stage no longer than the
demonstrations ever kept it, measured as `psl_dev.py` measures (its arguments pass through).

Where the teacher's decision has no cue in the events (the wait before Task 1's turn, the stop
in Task 3's corner, a corner begun out of the IR's range), PSL must count identical stages, and
where its hypotheses are too short to count that far it repeats the last action. The probe
learns, from the demonstrations' events, how many stages in a row each (observation event,
action event) pair ever lasted, and which actions ended those runs where the observation stayed
the same. Acting (a pair whose runs no action ended: the nearest one of the same action whose
were, by level steps), once the present pair has lasted longer than that (``QUANTILE`` of the
demonstrated runs instead of the longest, if set), it takes the action that most often ended
them and holds it for the median number of stages the demonstrations held it (``HOLD=0``: one
stage). The probe patches ``PSLAgent.fit`` and ``PSLAgent.act``; run it with ``--workers 1`` (the
patches live in this process), and ``BASELINE=1`` for the same run unpatched:

    python3 scripts/run_length_dev.py --sets 4 --rollouts 20 --workers 1
    BASELINE=1 python3 scripts/run_length_dev.py --sets 4 --rollouts 20 --workers 1
"""

from __future__ import annotations

import dataclasses
import os
import runpy
import sys
from collections import Counter
from itertools import pairwise
from pathlib import Path

import numpy as np

from psl_gym.agents import psl_agent
from psl_gym.agents.encoding import is_action_event

QUANTILE = float(os.environ["QUANTILE"]) if os.environ.get("QUANTILE") else None

plain_fit = psl_agent.PSLAgent.fit
plain_act = psl_agent.PSLAgent.act


def run_statistics(sequences: list[list]) -> tuple[dict, dict, dict]:
    """(pair -> the stage count after which it ends; pair -> Counter of the actions that
    ended its runs with the observation unchanged; (pair, action) -> how many stages in a row
    that action then lasted, whatever the observations)."""
    lengths: dict[tuple, list[int]] = {}
    enders: dict[tuple, Counter] = {}
    holds: dict[tuple, list[int]] = {}
    for sequence in sequences:
        stages = [
            (before, after)
            for before, after in pairwise(sequence)
            if not is_action_event(before) and is_action_event(after)
        ]
        run = 1
        for index, (first, second) in enumerate(pairwise([*stages, None])):
            if second == first:
                run += 1
                continue
            lengths.setdefault(first, []).append(run)
            if second is not None and second[0] == first[0]:
                enders.setdefault(first, Counter())[second[1]] += 1
                after = [action for _, action in stages[index + 1 :]]
                held = next((k for k, a in enumerate(after) if a != second[1]), len(after))
                holds.setdefault((first, second[1]), []).append(held)
            run = 1
    limits = {
        pair: (max(runs) if QUANTILE is None else float(np.quantile(runs, QUANTILE)))
        for pair, runs in lengths.items()
    }
    hold_stages = {key: int(np.median(runs)) for key, runs in holds.items()}
    return limits, enders, hold_stages


def fit(self, sequences, **kwargs):  # noqa: ANN001, ANN003, ANN201
    passes = plain_fit(self, sequences, **kwargs)
    self.run_limits, self.run_enders, self.run_holds = run_statistics(self.demonstrations)
    return passes


def nearest_pair(enders: dict, pair: tuple) -> tuple | None:
    """The demonstrated pair of the same action, with runs its action ended, whose observation
    is fewest level steps from ``pair``'s (the first of equals; ``pair`` itself if it is one)."""
    levels, action = pair
    same = [known for known in enders if known[1] == action and len(known[0]) == len(levels)]
    if not same:
        return None

    def steps(known: tuple) -> int:
        return sum(abs(a - b) for a, b in zip(known[0], levels, strict=True))

    return min(same, key=steps)


HOLD = os.environ.get("HOLD", "1") == "1"  # keep the ender as long as the demonstrations did
probe = {"pair": None, "run": 0, "overrides": 0, "hold": None, "left": 0}  # one env at a time


def with_action(memory, action):  # noqa: ANN001, ANN201
    """``memory`` with its last action replaced."""
    return dataclasses.replace(memory, history=(*memory.history[:-1], action), last_action=action)


def act(self, memory, observation, levels=None):  # noqa: ANN001, ANN201
    if not memory.history:
        probe.update(pair=None, run=0, hold=None, left=0)
    action, memory = plain_act(self, memory, observation, levels)
    if probe["left"] > 0:  # holding the action that ended the demonstrated runs
        probe["left"] -= 1
        action = probe["hold"]
        memory = with_action(memory, action)
    else:
        pair = (memory.levels, action)
        run = probe["run"] + 1 if pair == probe["pair"] else 1
        limits, enders = getattr(self, "run_limits", {}), getattr(self, "run_enders", {})
        known = nearest_pair(enders, pair)
        limit = None if known is None else max(limits[known], limits.get(pair, 0))
        if limit is not None and run > limit:
            action = enders[known].most_common(1)[0][0]
            memory = with_action(memory, action)
            probe["overrides"] += 1
            if HOLD:
                probe["hold"] = action
                probe["left"] = max(self.run_holds.get((known, action), 0) - 1, 0)
    pair = (memory.levels, action)
    probe["run"] = probe["run"] + 1 if pair == probe["pair"] else 1
    probe["pair"] = pair
    return action, memory


if __name__ == "__main__":
    if not os.environ.get("BASELINE"):
        psl_agent.PSLAgent.fit = fit
        psl_agent.PSLAgent.act = act
    sys.argv = ["psl_dev.py", *sys.argv[1:]]
    runpy.run_path(str(Path(__file__).with_name("psl_dev.py")), run_name="__main__")
