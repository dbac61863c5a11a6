"""Evaluate an agent (or the scripted teacher) on an env: success, phases, collisions, help needed.

``psl-gym evaluate KheperaLoad-v0 --agent load.agent.json.gz --episodes 20 --seed 500000``
plays 20 episodes (seeds 500000, 500001, ...) and reports the success rate, the task phases reached,
collisions, steps, the agent's no-match fallbacks and the episodes where the robot got stuck
(the paper's "needed help"). ``--json`` prints one JSON object instead.

Without ``--seed`` a psl-gym task plays the benchmark protocol's development layouts of set 0
(docs/benchmark.md): the layouts to try an agent on while working on it. Its test layouts, which
give the reported figures, are ``psl-gym benchmark``'s; the demonstrations' seeds are neither.

Stuck: in an episode it did not complete, the robot stayed within 20 mm and 20 degrees of one
pose for 10 s (``--stuck-after``), standing or pushing against a wall; the episode ends there,
as a person would step in to help. An env without a pose (``KheperaSerial-v0`` without
``odometry=True`` reports NaNs) is never taken for stuck.

An agent file names the envs it was trained on; another of psl-gym's simulated tasks is refused
(a Task 1 agent in Task 2's corridor fails without saying why), while ``KheperaSerial-v0`` (the
real robot) and envs from outside psl-gym with the agent's spaces are allowed. ``--any-env``
allows every env, for deliberate transfer experiments.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from psl_gym.agents.loading import REAL_ROBOT_ENV_ID
from psl_gym.cli.common import (
    CommandError,
    add_env_kwargs_argument,
    default_seed,
    episodes_argument,
    placement_prompt,
    seed_argument,
    user_errors,
)
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.experiments.evaluation import (
    STUCK_AFTER_S,
    evaluate_policy_on_env,
    plot_demonstration_and_repetition,
)
from psl_gym.experiments.plotting import require_matplotlib
from psl_gym.fileio import check_writable


def format_report(report: dict[str, Any]) -> str:
    episodes = report["episodes"]
    no_match = report["no_match_events"]
    mean_steps = report["mean_steps"]
    phases = ", ".join(
        f"{phase} {count}/{episodes}" for phase, count in report["phases_reached"].items()
    )
    where_asked = ", ".join(f"{phase} {count}" for phase, count in report["help_phases"].items())
    # a seed places a simulated robot; the real one stands where a person put it
    seeded = "" if report["env_id"] == REAL_ROBOT_ENV_ID else f" from seed {report['seed']}"
    return "\n".join(
        [
            f"{report['env_id']}: {report['agent']}, {episodes} episodes{seeded}",
            f"success rate      {100 * report['success_rate']:.0f} % "
            f"({report['successes']}/{episodes})",
            f"stuck (help)      {report['stuck_episodes']}",
            f"asked for help    {report['help_requests']} times in "
            f"{report['help_episodes']} episodes" + (f" ({where_asked})" if where_asked else ""),
            f"collisions        {report['collisions']} "
            f"(in {report['episodes_with_collisions']} episodes)",
            f"mean steps        {mean_steps:.0f} ({mean_steps * STAGE_DURATION_S:.1f} s)",
            f"no-match events   {'n/a' if no_match is None else no_match}",
            f"phases reached    {phases}",
        ]
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env_id", metavar="ENV_ID", help="e.g. KheperaLoad-v0")
    parser.add_argument("--agent", required=True, metavar="FILE|teacher", help="who drives")
    parser.add_argument(
        "--episodes", type=episodes_argument, default=20, help="episodes to play (default 20)"
    )
    parser.add_argument(
        "--seed",
        type=seed_argument,
        default=None,
        help="seed of the first episode (default: the task's development layouts of set 0)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_env_kwargs_argument(parser)
    parser.add_argument(
        "--stuck-after",
        type=float,
        default=STUCK_AFTER_S,
        metavar="SECONDS",
        help=f"end an episode as stuck after this long in one pose (default {STUCK_AFTER_S:g})",
    )
    parser.add_argument(
        "--plot", metavar="PNG", help="plot --dataset's first demonstration beside episode 1"
    )
    parser.add_argument("--dataset", metavar="ID", help="demonstrations for --plot")
    parser.add_argument(
        "--any-env",
        action="store_true",
        help="run the agent on an env it was not trained on (a transfer experiment)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from psl_gym.data.datasets import check_dataset_env_id, load_dataset

    if args.plot and not args.dataset:
        raise CommandError("--plot needs --dataset ID (the demonstrations to plot)")
    if args.seed is None:
        args.seed = default_seed(args.env_id)
    with user_errors():
        if args.plot:  # before any episode: a run on the robot is not repeated for a typo
            check_dataset_env_id(load_dataset(args.dataset), args.env_id)
            require_matplotlib()
            check_writable(args.plot)
        report = evaluate_policy_on_env(
            args.env_id,
            args.agent,
            args.episodes,
            args.seed,
            dict(args.env_kwarg),
            stuck_after_s=args.stuck_after,
            progress=not (args.no_progress or args.json),
            any_env=args.any_env,
            before_episode=placement_prompt(args.episodes),
        )
    if args.json:
        compact = {
            **report,
            "per_episode": [
                {k: v for k, v in r.items() if k != "poses"} for r in report["per_episode"]
            ],
        }
        print(json.dumps(compact), flush=True)
    else:
        print(format_report(report), flush=True)
    if args.plot:  # after the report, which a failing plot must not take with it
        with user_errors():
            plot_demonstration_and_repetition(
                args.dataset,
                args.agent,
                args.plot,
                env_id=args.env_id,
                seed=args.seed,
                env_kwargs=dict(args.env_kwarg),
                any_env=args.any_env,
            )
        if not args.json:
            print(f"trajectory plot: {args.plot}")
    return 0
