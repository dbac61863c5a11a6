"""Label every stage of recorded demonstrations with the behaviour a context agent recognizes.

``psl-gym recognize delivery-v0 --agent contexts.agent.json.gz`` reads every episode of the
dataset, recognizes at each stage the context (one per demonstrated behaviour, see
``psl-gym train --algo psl-contexts``) whose forward model explains the recent events best, as
the agent does while it drives, and, where the episodes carry the simulator's phases, scores
the labels against the sub-task each phase belongs to. ``--offline`` labels each episode with
hindsight instead (the whole episode at once, the demonstrator's actions as evidence too: the
segmentation that teaches the upper layer). ``--json`` prints
``{"accuracy": x, "stages": n, "per_context": {...}}``; ``--out DIR`` writes every stage's label
to ``DIR/recognition.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from psl_gym.cli.common import CommandError, check_distinct_datasets, user_errors

RESULT_FORMAT = "psl-gym-recognition"
RESULT_VERSION = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("datasets", nargs="+", metavar="DATASET_ID", help="Minari dataset ids")
    parser.add_argument("--agent", required=True, metavar="FILE", help="a context agent file")
    parser.add_argument("--json", action="store_true", help="print the scores as JSON")
    parser.add_argument("--out", metavar="DIR", help="write every stage's label here")
    parser.add_argument(
        "--offline",
        action="store_true",
        help="label each whole episode with hindsight, not stage by stage as the agent drives",
    )


def format_report(report: dict[str, Any]) -> str:
    if report["accuracy"] is None:
        return f"{report['stages']} stages scored: the episodes carry no phases"
    lines = [f"agreement with the phases   {100 * report['accuracy']:.1f} % of {report['stages']}"]
    for task, row in report["per_context"].items():
        lines.append(f"  {task:<26}{100 * row['accuracy']:.1f} % of {row['stages']}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from psl_gym.agents.contexts import ContextAgent
    from psl_gym.data.datasets import load_demonstrations
    from psl_gym.experiments.recognition import recognize_demonstrations
    from psl_gym.fileio import write_json_atomic

    check_distinct_datasets(args.datasets)  # its stages would be scored twice
    if args.out is not None and not args.out:
        raise CommandError("--out needs a folder")
    with user_errors():
        agent = ContextAgent.load(args.agent)
        demos = load_demonstrations(args.datasets)
        report = recognize_demonstrations(agent, demos, offline=args.offline)
        if not report["stages"] and report["accuracy"] is None and not report["episodes"]:
            raise CommandError("no episodes to recognize")
        if args.out:
            write_json_atomic(
                Path(args.out) / "recognition.json",
                {
                    "agent": args.agent,
                    "datasets": args.datasets,
                    "offline": args.offline,
                    **report,
                },
                file_format=RESULT_FORMAT,
                version=RESULT_VERSION,
            )
    summary = {key: report[key] for key in ("accuracy", "stages", "per_context")}
    print(json.dumps(summary) if args.json else format_report(report))
    return 0
