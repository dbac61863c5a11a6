"""Run the benchmark protocol: any agent on the tasks' held-out test layouts, pooled over
independent demonstration sets, with 95 % intervals.

``psl-gym benchmark KheperaLoad-v0 KheperaUnload-v0 --agent psl --sets 10 --rollouts 40``
records each set's teacher demonstrations (Task 4: Tasks 1-3's and one of its own), trains the
agent on them and plays the set's test layouts; ``--agent teacher`` plays every set's layouts,
an agent file set 0's (as it is: ``--sets`` ignored); ``--agent MODULE:FUNCTION`` trains a
learner of your own on each set (``FUNCTION(demonstrations) -> policy``). Rollouts and
training run in ``--workers`` processes (default: every core), or as Ray tasks with ``--ray
[ADDRESS]``. The protocol: ``docs/benchmark.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys

from psl_gym.cli.common import CommandError, user_errors
from psl_gym.experiments.protocol import BENCHMARK_ROLLOUTS, BENCHMARK_SETS, MAX_RUN_SEED


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env_ids", nargs="+", metavar="ENV_ID", help="tasks, e.g. KheperaLoad-v0")
    parser.add_argument(
        "--agent",
        action="append",
        required=True,
        metavar="AGENT",
        help="teacher, psl, psl-repeat, psl-stop, psl-nearest, bc, psl-contexts, "
        "psl-contexts-repeat, MODULE:FUNCTION (a trainer of your own: FUNCTION(demonstrations) "
        "-> policy, see docs/benchmark.md), or an agent file (repeatable)",
    )
    parser.add_argument(
        "--sets", type=int, default=BENCHMARK_SETS, help="demonstration sets per task"
    )
    parser.add_argument(
        "--rollouts", type=int, default=BENCHMARK_ROLLOUTS, help="test layouts per set"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"moves every seed range of the run (0..{MAX_RUN_SEED}): independent runs",
    )
    parser.add_argument(
        "--layouts",
        choices=["test", "development"],
        default="test",
        help="test layouts (reported figures) or development layouts (tuning)",
    )
    executor = parser.add_mutually_exclusive_group()
    executor.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: every core)"
    )
    executor.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run as Ray tasks: a local instance, or ADDRESS (ray://host:port or auto)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--out", metavar="DIR", help="write results.json, rollouts.csv and benchmark.png here"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def format_table(summary: dict) -> str:
    """Success and clean success with their intervals, per task and agent."""

    def rate(value: float, interval: list[float]) -> str:
        return f"{100 * value:5.1f} % [{100 * interval[0]:4.1f}, {100 * interval[1]:5.1f}]"

    width = max([14, *(len(row["agent"]) for row in summary["results"])])
    lines = [
        f"{'task':<20} {'agent':<{width}} {'rollouts':>8}  {'success [95 % CI]':<24} "
        f"{'clean success [95 % CI]':<24} {'stuck':>6} {'contact/min':>11}"
    ]
    for row in summary["results"]:
        lines.append(
            f"{row['env_id']:<20} {row['agent']:<{width}} {row['rollouts']:>8}  "
            f"{rate(row['success_rate'], row['success_ci95']):<24} "
            f"{rate(row['clean_success_rate'], row['clean_ci95']):<24} "
            f"{100 * row['stuck_rate']:5.1f}% {row['contact_per_min']:11.1f}"
        )
    if summary["partial"]:
        lines.append(f"PARTIAL: {summary['jobs_done']} of {summary['jobs']} sets finished")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from psl_gym.experiments.benchmark import benchmark
    from psl_gym.experiments.benchmark_files import write_outputs

    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, got {args.workers}")
    if args.out and os.path.lexists(args.out) and not os.path.isdir(args.out):
        raise CommandError(f"--out {args.out}: not a folder (checked before the run)")
    with user_errors():
        summary, results = benchmark(
            args.env_ids,
            args.agent,
            sets=args.sets,
            rollouts=args.rollouts,
            seed=args.seed,
            layouts=args.layouts,
            workers=args.workers,
            use_ray=args.ray is not None,
            ray_address=args.ray or None,
            progress=not (args.no_progress or args.json),
        )
    # the results first: writing the files can still fail, and must not take them along
    print(json.dumps(summary) if args.json else format_table(summary), flush=True)
    if args.out:
        with user_errors():
            write_outputs(args.out, summary, results)
        if not args.json:
            print(f"wrote {args.out}/results.json, rollouts.csv, benchmark.png")
    if summary["partial"]:
        if summary["worker_died"]:
            print("psl-gym benchmark: a worker process died; partial results kept", file=sys.stderr)
            return 1
        name = summary["signal"]
        how = f"terminated ({name})" if name else "interrupted"
        print(f"psl-gym benchmark: {how}; partial results kept", file=sys.stderr)
        return 128 + signal.Signals[name] if name else 130
    return 0
