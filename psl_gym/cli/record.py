"""Record demonstrations of an env as a Minari dataset (scripted teacher or an agent file).

``psl-gym record KheperaLoad-v0 --episodes 7 --dataset psl-gym/load/teacher-v0`` saves each
episode as soon as it ends, so Ctrl-C (or SIGTERM, SIGHUP) keeps every completed episode. With
``--overwrite`` the new dataset is built beside the old one and replaces it only once complete:
an interrupted overwrite leaves the old dataset as it was and discards the new episodes. One
recording per dataset at a time: a second one is refused.
"""

from __future__ import annotations

import argparse
import sys

from psl_gym.agents.loading import TEACHER
from psl_gym.cli.common import (
    add_env_kwargs_argument,
    episodes_argument,
    placement_prompt,
    seed_argument,
    user_errors,
)
from psl_gym.experiments.recording import RecordingInterrupted, record_dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env_id", metavar="ENV_ID", help="e.g. KheperaLoad-v0")
    parser.add_argument(
        "--episodes", type=episodes_argument, required=True, help="episodes to record"
    )
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed of the first episode")
    parser.add_argument(
        "--dataset", required=True, metavar="ID", help="Minari id, e.g. psl-gym/load/teacher-v0"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument(
        "--agent", default=TEACHER, metavar="teacher|FILE", help="who drives (default: teacher)"
    )
    add_env_kwargs_argument(parser)
    parser.add_argument(
        "--any-env",
        action="store_true",
        help="let an agent file drive an env it was not trained on (a transfer experiment)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    with user_errors():
        try:
            dataset = record_dataset(
                args.env_id,
                args.dataset,
                episodes=args.episodes,
                seed=args.seed,
                agent=args.agent,
                any_env=args.any_env,
                env_kwargs=dict(args.env_kwarg),
                overwrite=args.overwrite,
                progress=not args.no_progress,
                before_episode=placement_prompt(args.episodes),
            )
        except RecordingInterrupted as interrupted:
            print(interrupted, file=sys.stderr)  # what the dataset kept
            raise
    print(
        f"recorded {dataset.total_episodes} episodes ({dataset.total_steps} steps) of "
        f"{args.env_id} as dataset {args.dataset!r}"
    )
    return 0
