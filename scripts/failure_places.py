"""Where an agent's failed rollouts end: the phase, and the robot's place against the cylinder.

For each failed rollout of a task with a cylinder to load (Tasks 1 and 4), one JSON line: the
final phase, whether the robot stood still (stuck), how far its centre is from the layout's load
spot, the gap between robot and cylinder (mm; 0: touching), the cylinder's bearing from the
robot's heading (degrees) and how far the cylinder has moved from where it stood. Development
layouts by default; ``--layouts test`` only for final figures.

    PYTHONPATH=. python3 scripts/failure_places.py KheperaLoad-v0 --sets 2 --rollouts 20
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter

from psl_gym.agents.loading import make_env_and_policy
from psl_gym.envs.world.geometry import angle_difference
from psl_gym.envs.world.layouts import CYLINDER_RADIUS_MM
from psl_gym.envs.world.robot import ROBOT_RADIUS_MM
from psl_gym.experiments import benchmark


def place_of(world: object) -> dict[str, float | None]:
    """The robot's place against the load spot and the nearest cylinder on the floor."""
    x, y, heading = world.robot_pose
    layout = world.layout
    place: dict[str, float | None] = {
        "spot_mm": round(math.dist((x, y), layout.load_spot), 1),
        "gap_mm": None,
        "bearing_deg": None,
        "cylinder_moved_mm": None,
    }
    cylinder = world.nearest_cylinder((x, y))
    if cylinder is not None:
        cx, cy = world.cylinder_position(cylinder)
        gap = math.dist((x, y), (cx, cy)) - ROBOT_RADIUS_MM - CYLINDER_RADIUS_MM
        bearing = angle_difference(math.atan2(cy - y, cx - x), heading)
        place["gap_mm"] = round(max(gap, 0.0), 1)
        place["bearing_deg"] = round(math.degrees(bearing), 1)
        place["cylinder_moved_mm"] = round(math.dist((cx, cy), layout.cylinders[0]), 1)
    return place


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env_id", nargs="?", default="KheperaLoad-v0")
    parser.add_argument("--agent", default="psl")
    parser.add_argument("--sets", type=int, default=2)
    parser.add_argument("--rollouts", type=int, default=20)
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    args = parser.parse_args()
    jobs = benchmark.plan(
        [args.env_id], [args.agent], sets=args.sets, rollouts=args.rollouts, layouts=args.layouts
    )
    phases: Counter[str] = Counter()
    rollouts = successes = 0
    for job in jobs:
        policy, _ = benchmark.job_policy(job)
        env, policy = make_env_and_policy(job.env_id, policy, {})
        try:
            for seed in job.layout_seeds:
                outcome = benchmark.play(env, policy, seed)  # the world stays as it ended
                rollouts += 1
                if outcome.success:
                    successes += 1
                    continue
                world = env.unwrapped.world
                phases[outcome.final_phase] += 1
                row = {"set": job.set_index, "seed": seed, "phase": outcome.final_phase}
                row.update(stuck=outcome.stuck, carrying=world.carrying, **place_of(world))
                print(json.dumps(row))
        finally:
            env.close()
    print(json.dumps({"rollouts": rollouts, "successes": successes, "failed_in": dict(phases)}))


if __name__ == "__main__":
    main()
