"""The coaching experiment (psl_gym.experiments.coaching_study) on development layouts, where
the coach's settings are tuned: demonstrations only against robot-gated and teacher-gated
coaching from the same 3 demonstrations, clean success against teacher time.

    PYTHONPATH=. python3 scripts/coaching_dev.py --tasks KheperaLoad-v0 --runs 4 --rollouts 10 \\
        --help-threshold 0.2 --margin 0.3 --max-takeover 10 --out coaching-dev

``--layouts test`` gives the reported figures (as ``psl-gym reproduce``'s section does, at the
paper scale's size by default); nothing is chosen on them.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from psl_gym.experiments import coaching_study, protocol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scale = protocol.PAPER_SCALE
    parser.add_argument("--tasks", nargs="+", default=list(protocol.TASKS))
    parser.add_argument("--runs", type=int, default=scale.coaching_runs)
    parser.add_argument("--episodes", type=int, nargs="+", default=list(scale.coaching_episodes))
    parser.add_argument("--rollouts", type=int, default=scale.coaching_rollouts)
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    parser.add_argument(
        "--help-threshold", type=float, default=coaching_study.Settings.help_threshold
    )
    parser.add_argument("--margin", type=float, default=coaching_study.Settings.hand_back_margin)
    parser.add_argument(
        "--max-takeover", type=float, default=coaching_study.Settings.max_takeover_s
    )
    parser.add_argument(
        "--foresight",
        type=float,
        default=coaching_study.Settings.foresight_s,
        help="seconds the coach looks ahead for a crash (0: it steps in once the robot scrapes)",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", default="coaching-dev")
    args = parser.parse_args()
    summary = coaching_study.study(
        args.out,
        env_ids=args.tasks,
        scale=replace(
            scale,
            coaching_runs=args.runs,
            coaching_episodes=tuple(args.episodes),
            coaching_rollouts=args.rollouts,
        ),
        layouts=args.layouts,
        settings=coaching_study.Settings(
            args.help_threshold, args.margin, args.max_takeover, args.foresight
        ),
        workers=args.workers,
    )
    print(coaching_study.table(summary))
    print(json.dumps(summary["targets"]))


if __name__ == "__main__":
    main()
