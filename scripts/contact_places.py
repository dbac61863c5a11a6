"""Where an agent's rollouts touch the walls: near a corner of the corridors or along a straight,
and what the robot was doing when each contact began.

A contact begins at a stage in wall contact after one without. It is "near a corner" when the
robot's centre is within ``--corner-mm`` of a corner of the corridors' middle line (the
layout's turn points: the loop's corners in Task 2, the route's in Task 4; Tasks 1 and 3 list
none, so their contacts all count as "straight"), and the command of that stage is "straight"
(equal wheel speeds), "arc" (unequal, neither backwards: a steering key), "spin" (opposite
signs), "back" or "stop". Trained agents learn
from each set's demonstrations and play as in the benchmark (a stuck robot ends the rollout).
Development layouts by default; ``--layouts test`` only for final figures.

    PYTHONPATH=. python3 scripts/contact_places.py KheperaCorridor-v0 --agent psl --sets 2
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter

from psl_gym.agents.loading import make_env_and_policy
from psl_gym.data.episodes import run_episode
from psl_gym.experiments import benchmark
from psl_gym.experiments.evaluation import STUCK_AFTER_S, StuckDetector


def command_kind(left: int, right: int) -> str:
    """What a pair of wheel speeds does (module docstring)."""
    if left == right:
        return "stop" if left == 0 else "straight" if left > 0 else "back"
    if left >= 0 and right >= 0:
        return "arc"
    return "spin" if left * right < 0 else "back"


def main() -> None:
    """Per rollout its contact count, then one JSON summary (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id", nargs="?", default="KheperaCorridor-v0")
    parser.add_argument("--agent", default="psl")
    parser.add_argument("--sets", type=int, default=2)
    parser.add_argument("--rollouts", type=int, default=10)
    parser.add_argument("--corner-mm", type=float, default=100.0)
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    args = parser.parse_args()
    jobs = benchmark.plan(
        [args.env_id], [args.agent], sets=args.sets, rollouts=args.rollouts, layouts=args.layouts
    )
    places: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    rollouts = touched = contact_stages = 0
    for job in jobs:
        policy, _ = benchmark.job_policy(job)
        env, policy = make_env_and_policy(job.env_id, policy, {})
        try:
            for seed in job.layout_seeds:
                stop = StuckDetector(STUCK_AFTER_S).update  # as the benchmark plays
                episode = run_episode(env, policy, seed=seed, deterministic=True, stop=stop)
                corners = env.unwrapped.world.layout.turn_points
                rollouts += 1
                before, onsets = False, 0
                for info in episode.infos[1:]:
                    contact = bool(info["collision"])
                    contact_stages += contact
                    if contact and not before:
                        onsets += 1
                        x, y, _ = info["pose"]
                        near = min((math.dist((x, y), c) for c in corners), default=math.inf)
                        places["corner" if near <= args.corner_mm else "straight"] += 1
                        kinds[command_kind(*info["command"])] += 1
                    before = contact
                touched += onsets > 0
                print(json.dumps({"set": job.set_index, "seed": seed, "contacts": onsets}))
        finally:
            env.close()
    print(
        json.dumps(
            {
                "rollouts": rollouts,
                "rollouts_touching": touched,
                "contact_stages": contact_stages,
                "contacts": sum(places.values()),
                "where": dict(places),
                "command": dict(kinds),
            }
        )
    )


if __name__ == "__main__":
    main()
