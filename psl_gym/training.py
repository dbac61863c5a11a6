"""Train an agent on recorded demonstrations (PSL by default) and print the Table 1 figures.

``psl-gym train load-v0 --out load.agent.json.gz`` trains PSL on every episode of the Minari
dataset ``load-v0`` until a pass predicts 98 % of the demonstrated events (the paper's
criterion), saves the agent and prints training events, library size and mean |h|.
``--algo bc`` / ``--algo ppo`` train the Stable-Baselines3 baselines instead.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from psl_gym.agents.encoding import (
    DEFAULT_CLOSE_THRESHOLD,
    DEFAULT_HYSTERESIS,
    DEFAULT_MEDIUM_THRESHOLD,
)
from psl_gym.agents.psl_agent import DEFAULT_FALLBACK, FALLBACKS
from psl_gym.recording import add_env_kwargs_argument, seed_argument


def format_statistics(stats: dict[str, Any]) -> str:
    """Table 1's row (training events, library size, mean |h|) and how training went."""

    def percent(fraction: float | None) -> str:
        return "n/a" if fraction is None else f"{100 * fraction:.1f} %"

    accuracy_text = (
        f"{percent(stats.get('final_accuracy'))} of events, "
        f"{percent(stats.get('final_action_accuracy'))} of actions"
    )
    return "\n".join(
        [
            f"training events   {stats['training_events']}",
            f"library size      {stats['library_size']}",
            f"mean |h|          {stats['mean_length']:.2f}",
            f"longest |h|       {stats['max_length']}",
            f"passes            {stats['passes']} (last pass predicted {accuracy_text})",
        ]
    )


def train_psl(
    dataset_ids: list[str],
    out: str,
    *,
    env_id: str | None = None,
    medium_threshold: float = DEFAULT_MEDIUM_THRESHOLD,
    close_threshold: float = DEFAULT_CLOSE_THRESHOLD,
    target_accuracy: float = 0.98,
    max_passes: int = 50,
    max_length: int | None = None,
    criterion: str = "events",
    fallback: str = DEFAULT_FALLBACK,
    hysteresis: float = DEFAULT_HYSTERESIS,
) -> Any:
    """Train, save to ``out`` and return a :class:`~psl_gym.agents.PSLAgent`.

    With ``env_id`` the datasets must fit that env's spaces; they may come from other envs
    (Task 4 learns from the sub-tasks' demonstrations too).
    """
    from psl_gym.agents import EventEncoder, PSLAgent
    from psl_gym.learners import PSL
    from psl_gym.recording import InputError, check_dataset_spaces, load_dataset, make_env

    if not 0 < target_accuracy <= 1:
        raise InputError(f"the target accuracy must be in (0, 1], got {target_accuracy}")
    try:
        encoder = EventEncoder(medium_threshold, close_threshold, hysteresis)
        # a dry run on no data checks every option before the datasets are read
        learner = PSL(max_length=max_length)
        PSLAgent(learner, encoder=encoder, fallback=fallback).fit(
            [], max_passes=max_passes, criterion=criterion
        )
    except ValueError as exc:  # bad thresholds, max length, fallback, criterion or pass limit
        raise InputError(str(exc)) from None
    if env_id is not None:
        env = make_env(env_id)
        for dataset_id in dataset_ids:
            check_dataset_spaces(
                load_dataset(dataset_id), env.observation_space, env.action_space, env_id
            )
        env.close()
    agent = PSLAgent.from_datasets(
        dataset_ids,
        encoder=encoder,
        target_accuracy=target_accuracy,
        max_passes=max_passes,
        max_length=max_length,
        criterion=criterion,
        fallback=fallback,
    )
    agent.save(out)
    return agent


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("datasets", nargs="*", metavar="DATASET_ID", help="Minari dataset ids")
    parser.add_argument("--out", required=True, metavar="FILE", help="where to save the agent")
    parser.add_argument("--algo", choices=["psl", "bc", "ppo"], default="psl")
    parser.add_argument("--env", metavar="ENV_ID", help="env the agent is for (required by ppo)")
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed (bc, ppo)")
    parser.add_argument("--timesteps", type=int, default=100_000, help="ppo env steps")
    add_env_kwargs_argument(parser)
    psl = parser.add_argument_group("psl")
    psl.add_argument("--target-accuracy", type=float, default=0.98, metavar="FRACTION")
    psl.add_argument("--max-passes", type=int, default=50, metavar="N")
    psl.add_argument("--max-length", type=int, default=None, metavar="N", help="longest body")
    psl.add_argument(
        "--criterion",
        choices=["events", "actions"],
        default="events",
        help="what --target-accuracy counts: all events (the paper) or action events only",
    )
    psl.add_argument(
        "--fallback",
        choices=list(FALLBACKS),
        default=DEFAULT_FALLBACK,
        help="what the agent does where no hypothesis matches (see psl_gym.agents.psl_agent)",
    )
    psl.add_argument(
        "--medium-threshold", type=float, default=DEFAULT_MEDIUM_THRESHOLD, metavar="READING"
    )
    psl.add_argument(
        "--close-threshold", type=float, default=DEFAULT_CLOSE_THRESHOLD, metavar="READING"
    )
    psl.add_argument(
        "--hysteresis",
        type=float,
        default=DEFAULT_HYSTERESIS,
        metavar="MARGIN",
        help="the IR encoder's relative margin (0: plain thresholds); record with the same",
    )
    parser.add_argument("--json", action="store_true", help="print the statistics as JSON")


def _baselines() -> Any:
    import importlib

    from psl_gym.cli import CommandError

    try:
        # import_module, not ``from psl_gym.agents import baselines``: it honours sys.modules
        return importlib.import_module("psl_gym.agents.baselines")
    except ImportError as exc:
        raise CommandError(
            f"the SB3 baselines are not available ({exc}); "
            "install them with: pip install 'psl-gym[sb3]'"
        ) from None


def run(args: argparse.Namespace) -> int:
    from psl_gym.cli import CommandError
    from psl_gym.recording import user_errors

    if args.algo in ("psl", "bc") and not args.datasets:
        raise CommandError(f"--algo {args.algo} needs at least one DATASET_ID")
    if args.algo == "ppo" and not args.env:
        raise CommandError("--algo ppo needs --env ENV_ID")
    if args.algo != "ppo" and args.env_kwarg:
        # PSL and BC learn from the datasets, whose spec already fixed the env's arguments
        raise CommandError(f"--env-kwarg is for --algo ppo only, not --algo {args.algo}")
    with user_errors():
        if args.algo == "bc":
            _baselines().train_bc(args.datasets, args.out, seed=args.seed)
            print(f"saved BC agent to {args.out}")
            return 0
        if args.algo == "ppo":
            _baselines().train_ppo(
                args.env,
                args.out,
                timesteps=args.timesteps,
                seed=args.seed,
                env_kwargs=dict(args.env_kwarg),
            )
            print(f"saved PPO agent to {args.out}")
            return 0
        agent = train_psl(
            args.datasets,
            args.out,
            env_id=args.env,
            medium_threshold=args.medium_threshold,
            close_threshold=args.close_threshold,
            target_accuracy=args.target_accuracy,
            max_passes=args.max_passes,
            max_length=args.max_length,
            criterion=args.criterion,
            fallback=args.fallback,
            hysteresis=args.hysteresis,
        )
    stats = agent.statistics()
    if args.json:
        print(json.dumps({"out": args.out, "datasets": args.datasets, **stats}))
    else:
        print(format_statistics(stats))
        print(f"saved PSL agent to {args.out}")
    return 0
