"""Reproduce the paper on the simulator under the benchmark protocol: demonstrations, PSL,
Table 1, Fig. 3, success over demonstration sets and against demonstrations.

``psl-gym reproduce --out results`` runs the paper's experiments end to end and writes
``results/report.md`` with its tables and figures (the sections:
:mod:`psl_gym.experiments.reproduce`). Every figure is measured on the protocol's test layouts
(docs/benchmark.md), on every core. ``--quick`` is a much smaller run for tests and a first
look; ``--seed`` moves every seed range, for an independent run.
"""

from __future__ import annotations

import argparse

from psl_gym.agents.psl_agent import CRITERIA, FALLBACKS
from psl_gym.cli.common import CommandError, user_errors
from psl_gym.experiments.protocol import MAX_PER_SET, MAX_RUN_SEED, PAPER_SCALE, QUICK_SCALE
from psl_gym.experiments.reproduce import reproduce
from psl_gym.experiments.reproduce_sections import TrainingOptions


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="psl-reproduce", metavar="DIR", help="results folder")
    parser.add_argument("--quick", action="store_true", help="a much smaller run (under a minute)")

    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"the run's seed: moves every seed range (0..{MAX_RUN_SEED}; docs/benchmark.md)",
    )
    parser.add_argument("--rollouts", type=int, default=None, help="evaluation episodes per task")
    parser.add_argument("--no-bc", action="store_true", help="no behaviour cloning beside PSL")
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: every core)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    psl = parser.add_argument_group("psl")
    defaults = TrainingOptions()
    psl.add_argument(
        "--criterion",
        choices=CRITERIA,
        default=defaults.criterion,
        help="what --target-accuracy counts: all events (the paper) or action events only",
    )
    psl.add_argument(
        "--target-accuracy",
        type=float,
        default=defaults.target_accuracy,
        help=f"train until a pass predicts this share (default {defaults.target_accuracy:g})",
    )
    psl.add_argument(
        "--max-passes",
        type=int,
        default=defaults.max_passes,
        help=f"passes over the demonstrations at most (default {defaults.max_passes})",
    )
    psl.add_argument(
        "--fallback",
        choices=FALLBACKS,
        default=defaults.fallback,
        help="what the agent does where no hypothesis matches (see psl_gym.agents.psl_agent)",
    )
    psl.add_argument(
        "--hysteresis",
        type=float,
        default=defaults.hysteresis,
        help="the IR encoder's relative margin (0: plain thresholds)",
    )


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    scale = QUICK_SCALE if args.quick else PAPER_SCALE
    if args.rollouts is not None:
        if not 1 <= args.rollouts <= MAX_PER_SET:  # before step 1, not at the benchmark's step
            raise CommandError(f"--rollouts must be from 1 to {MAX_PER_SET}, got {args.rollouts}")
        scale = replace(
            scale,
            rollouts=args.rollouts,
            curve_rollouts=args.rollouts,
        )
    if args.no_bc:
        scale = replace(scale, bc=False)
    if not 0 <= args.seed <= MAX_RUN_SEED:
        raise CommandError(f"--seed must be from 0 to {MAX_RUN_SEED}, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, got {args.workers}")
    if not 0 < args.target_accuracy <= 1:
        raise CommandError(f"--target-accuracy must be in (0, 1], got {args.target_accuracy}")
    if args.max_passes < 1:
        raise CommandError(f"--max-passes must be at least 1, got {args.max_passes}")
    options = TrainingOptions(
        args.criterion, args.target_accuracy, args.max_passes, args.fallback, args.hysteresis
    )
    try:
        options.encoder()  # the encoder's own rule: the medium band must stay below the close
    except ValueError as exc:
        raise CommandError(f"--hysteresis: {exc}") from None
    with user_errors():
        result = reproduce(
            args.out,
            scale=scale,
            options=options,
            seed=args.seed,
            progress=not args.no_progress,
            workers=args.workers,
        )
    print(f"wrote {result.out_dir / 'report.md'} in {result.timings['total']:.0f} s")
    return 0
