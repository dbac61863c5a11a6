"""What a demonstration set shows PSL: its observation events, how often the teacher's key
changed with nothing new in the observation for the half second before, and what the forward
sensors read where the teacher began a turn and where it first stopped; and how much the view
tells about the key: the share of stages whose action is the most common one overall, the most
common one for the stage's observation event, for that event and the action before, and (what
the teacher steers by, read from the true pose) for the robot's heading off the corridor's axis
in 3-degree bins.

The teacher steers on the pose it sees from above; a key change that follows 0.5 s of an
unchanged observation event (longer than its 0.2-0.4 s reaction time) has no cause PSL can see.
A turn is a rotation that brings the robot to a new quarter-turn heading (a corner, the turn
after loading); its start is found from the true pose, which only this analysis reads.

    PYTHONPATH=. python3 scripts/demo_stats.py --set 0
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter, defaultdict

import numpy as np

from psl_gym.agents.encoding import EventEncoder
from psl_gym.agents.psl_agent import demonstration_events
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.experiments import benchmark, protocol

UNCHANGED_STAGES = 5  # 0.5 s at 10 Hz
FORWARD_SENSORS = slice(1, 5)  # the 45-degree and the two front sensors
TURNING_RAD = 0.002  # per stage: less is standing or driving straight
HEADING_BIN_RAD = math.radians(3.0)  # the true heading off the nearest quarter turn, binned


def turn_starts(headings_rad: np.ndarray) -> list[int]:
    """First stages of the rotations that bring the robot to a new quarter-turn heading."""
    unwrapped = np.unwrap(headings_rad)
    quarter = np.round(unwrapped / (math.pi / 2))
    starts = set()
    for change in np.nonzero(np.diff(quarter))[0]:
        sign = np.sign(quarter[change + 1] - quarter[change])
        stage = int(change)
        while stage > 0 and (unwrapped[stage] - unwrapped[stage - 1]) * sign > TURNING_RAD:
            stage -= 1
        starts.add(stage)
    return sorted(starts)


def majority_share(pairs: list[tuple]) -> float:
    """The share of ``(condition, action)`` pairs whose action is its condition's most common."""
    by_condition: defaultdict[object, Counter] = defaultdict(Counter)
    for condition, action in pairs:
        by_condition[condition][action] += 1
    hits = sum(counts.most_common(1)[0][1] for counts in by_condition.values())
    return round(hits / max(len(pairs), 1), 3)


def main() -> None:
    """One JSON line per task (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", type=int, default=0)
    parser.add_argument("--tasks", nargs="+", default=list(protocol.TASKS[:3]))
    args = parser.parse_args()
    for task in args.tasks:
        seeds = protocol.demonstration_seeds(
            task, args.set, protocol.PAPER_SCALE.demonstrations[task]
        )
        demos = benchmark.demonstrations([(task, tuple(seeds))])
        sequences = demonstration_events(demos, EventEncoder())
        observations, actions, changes, unseen, stages = set(), set(), 0, 0, 0
        all_far = turns = turns_seen = stops = stops_seen = 0
        by_nothing, by_view, by_view_and_key, by_heading = [], [], [], []
        for episode, sequence in zip(demos.episodes, sequences, strict=True):
            seen, sent = sequence[0::2], sequence[1::2]
            all_far += sum(not any(view) for view in seen[1:])
            headings = np.asarray([info["pose"][2] for info in episode.infos])
            for stage in turn_starts(headings):
                turns += 1
                turns_seen += any(seen[stage][FORWARD_SENSORS])
            first_stop = next(  # the first stop after driving: at the cylinder, the corner
                (k for k in range(1, len(sent)) if sent[k] == (0, 0) != sent[k - 1]), None
            )
            if first_stop is not None:
                stops += 1
                stops_seen += any(seen[first_stop][FORWARD_SENSORS])
            observations.update(seen)
            actions.update(sent)
            stages += len(sent)
            for k, action in enumerate(sent):  # action k is taken after seeing view k
                by_nothing.append(((), action))
                by_view.append((seen[k], action))
                by_view_and_key.append(((seen[k], sent[k - 1] if k else None), action))
                off_axis = (headings[k] + math.pi / 4) % (math.pi / 2) - math.pi / 4
                by_heading.append((round(off_axis / HEADING_BIN_RAD), action))
            for k in range(1, len(sent)):
                if sent[k] != sent[k - 1]:
                    changes += 1
                    unseen += len(set(seen[max(0, k - UNCHANGED_STAGES) : k + 1])) == 1
        print(
            json.dumps(
                {
                    "task": task,
                    "demonstrations": len(sequences),
                    "stages": stages,
                    "observation_events": len(observations),
                    "action_events": len(actions),
                    "key_changes_per_s": round(changes / (stages * STAGE_DURATION_S), 2),
                    "changes_after_unchanged_0_5_s": round(unseen / max(changes, 1), 3),
                    "stages_all_far": round(all_far / max(stages, 1), 3),
                    "turns": turns,
                    "turns_begun_with_a_forward_sensor_above_far": turns_seen,
                    "first_stops": stops,
                    "first_stops_with_a_forward_sensor_above_far": stops_seen,
                    "key_is_the_most_common": majority_share(by_nothing),
                    "key_is_the_most_common_for_the_view": majority_share(by_view),
                    "for_the_view_and_the_key_before": majority_share(by_view_and_key),
                    "for_the_true_heading": majority_share(by_heading),
                }
            )
        )


if __name__ == "__main__":
    main()
