"""How clean the scripted teachers' demonstrations are: success, and success without wall contact.

Per task, over ``--seeds`` episodes (seeds ``--seed``, ``--seed + 1``, ...) recorded as
``psl-gym record`` records them (``deterministic=False``: the teacher's mistakes on), it prints
the share of episodes that succeed, of those that succeed without touching a wall at any stage
(``info["collision"]`` False throughout; pushing the cylinder is not wall contact), and the
wall-contact stages per episode (mean and maximum).

    python scripts/teacher_quality.py [--seeds 40] [--seed 500000] [--deterministic]
    python scripts/teacher_quality.py --max-speed 40  # the default: 20 (160 mm/s)
    python scripts/teacher_quality.py --protocol 10

The default seeds are the protocol's development layouts, where the teacher is tuned.
``--protocol SETS`` instead plays each task's paper-scale demonstration seeds of sets 0 to
SETS - 1 (the demonstrations the benchmark records) and lists every one that fails or touches a
wall.
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import psl_gym  # noqa: F401  (registers the envs)
from psl_gym.agents.teachers import make_teacher
from psl_gym.data.episodes import run_episode
from psl_gym.envs.khepera import DEFAULT_MAX_SPEED
from psl_gym.experiments.protocol import PAPER_SCALE, SEED_RANGES, TASKS, demonstration_seeds


def outcome(episode) -> tuple[bool, int]:  # noqa: ANN001
    """Whether the episode succeeded, and its stages in wall contact."""
    touched = sum(bool(info["collision"]) for info in episode.infos[1:])
    return bool(episode.infos[-1]["is_success"]), touched


def quality(
    env_id: str, seeds: range, deterministic: bool = False, max_speed: int = DEFAULT_MAX_SPEED
) -> dict[str, float]:
    """Success rate, clean success rate and wall-contact stages of the teacher on ``seeds``."""
    env = gym.make(env_id, max_speed=max_speed)
    teacher = make_teacher(env)
    successes = clean = 0
    contacts, stages = [], []
    for seed in seeds:
        episode = run_episode(env, teacher, seed=seed, deterministic=deterministic)
        success, touched = outcome(episode)
        successes += success
        clean += success and touched == 0
        contacts.append(touched)
        stages.append(len(episode))
    env.close()
    count = len(seeds)
    return {
        "success": successes / count,
        "clean": clean / count,
        "contact_mean": sum(contacts) / count,
        "contact_max": max(contacts),
        "stages_mean": sum(stages) / count,
    }


def protocol_demonstrations(env_id: str, sets: int) -> None:
    """Print the task's count of paper-scale demonstrations in ``sets`` sets, and each one that
    fails or touches a wall."""
    env = gym.make(env_id)
    teacher = make_teacher(env)
    count = 0
    for set_index in range(sets):
        for seed in demonstration_seeds(env_id, set_index, PAPER_SCALE.demonstrations[env_id]):
            episode = run_episode(env, teacher, seed=seed, deterministic=False)
            success, touched = outcome(episode)
            count += 1
            if touched or not success:
                print(
                    f"  {env_id} set {set_index} seed {seed}: success {success}, {len(episode)} "
                    f"stages, {touched} in wall contact, last phase {episode.infos[-1]['phase']}"
                )
    env.close()
    print(f"{env_id}: {count} demonstrations")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=40, help="episodes per task")
    parser.add_argument(
        "--seed",
        type=int,
        default=SEED_RANGES["development"],
        help="the first episode's seed (default: the protocol's development layouts)",
    )
    parser.add_argument("--deterministic", action="store_true", help="no teacher mistakes")
    parser.add_argument("--max-speed", type=int, default=DEFAULT_MAX_SPEED, help="native units")
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), help="env ids")
    parser.add_argument(
        "--protocol", type=int, metavar="SETS", help="the protocol's demonstrations of SETS sets"
    )
    args = parser.parse_args()
    if args.protocol is not None:
        for env_id in args.tasks:
            protocol_demonstrations(env_id, args.protocol)
        return
    seeds = range(args.seed, args.seed + args.seeds)
    print(f"{'task':22} {'success':>8} {'clean':>8} {'contact/ep':>11} {'max':>5} {'stages':>7}")
    for env_id in args.tasks:
        q = quality(env_id, seeds, args.deterministic, args.max_speed)
        print(
            f"{env_id:22} {q['success']:8.0%} {q['clean']:8.0%} {q['contact_mean']:11.1f} "
            f"{q['contact_max']:5d} {q['stages_mean']:7.0f}"
        )


if __name__ == "__main__":
    main()
