"""What a demonstration set shows PSL: its observation events, and how often the teacher's key
changed with nothing new in the observation for the half second before.

The teacher steers on the pose it sees from above; a key change that follows 0.5 s of an
unchanged observation event (longer than its 0.2-0.4 s reaction time) has no cause PSL can see.

    PYTHONPATH=. python3 scripts/demo_stats.py --set 0
"""

from __future__ import annotations

import argparse
import json

from psl_gym.agents.encoding import EventEncoder
from psl_gym.agents.psl_agent import demonstration_events
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.experiments import benchmark, protocol

UNCHANGED_STAGES = 5  # 0.5 s at 10 Hz


def main() -> None:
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
        for sequence in sequences:
            seen, sent = sequence[0::2], sequence[1::2]
            observations.update(seen)
            actions.update(sent)
            stages += len(sent)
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
                }
            )
        )


if __name__ == "__main__":
    main()
