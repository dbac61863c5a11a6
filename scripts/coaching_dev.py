"""The coaching experiment (psl_gym.experiments.coaching_study) on development layouts, where
the coach's settings are tuned: demonstrations only against robot-gated and teacher-gated
coaching from the same 3 demonstrations, clean success against teacher time.

    PYTHONPATH=. python3 scripts/coaching_dev.py --tasks KheperaLoad-v0 --runs 4 --rollouts 10 \\
        --help-threshold 0.2 --margin 0.3 --max-takeover 10 --out coaching-dev

``--layouts test`` gives the reported figures (as ``psl-gym reproduce``'s section does, at the
paper scale's size by default); nothing is chosen on them. ``--untested`` learns every takeover
untested, as an agent file written before version 4 does (the agents forget their
demonstrations after training), for a comparison with the agent's rule in the same session.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.experiments import coaching_study, protocol


def forget_demonstrations() -> None:
    """Make every agent trained in this process (and its forked workers) learn takeovers
    untested: ``PSLAgent.fit`` keeps no demonstrations."""
    fit = PSLAgent.fit

    def fit_forgetting(self, sequences, **options):
        passes = fit(self, sequences, **options)
        self.demonstrations = []
        return passes

    PSLAgent.fit = fit_forgetting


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
    parser.add_argument("--seed", type=int, default=0, help="the run seed (fresh runs: 1, 2, ...)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", default="coaching-dev")
    parser.add_argument("--untested", action="store_true", help="takeovers learned untested")
    args = parser.parse_args()
    if args.untested:
        forget_demonstrations()
    summary = coaching_study.study(
        args.out,
        env_ids=args.tasks,
        scale=replace(
            scale,
            coaching_runs=args.runs,
            coaching_episodes=tuple(args.episodes),
            coaching_rollouts=args.rollouts,
        ),
        seed=args.seed,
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
