"""Train an agent on recorded demonstrations (PSL by default) and print the Table 1 figures.

``psl-gym train load-v0 --out load.agent.json.gz`` trains PSL on every episode of the Minari
dataset ``load-v0`` until a pass predicts 98 % of the demonstrated events (the paper's
criterion), saves the agent and prints training events, library size and mean |h|.
``--algo bc`` / ``--algo ppo`` train the Stable-Baselines3 baselines instead (PPO with a
progress bar; ``--no-progress`` hides it). A dataset named twice is refused: its episodes would
count twice.
"""

from __future__ import annotations

import argparse
import json
import textwrap
from typing import Any

from psl_gym.agents.contexts import (
    DEFAULT_FRACTION,
    DEFAULT_SWITCH_COST,
    LENGTHS,
    MAX_FRACTION,
    MAX_SWITCH_COST,
)
from psl_gym.agents.encoding import (
    DEFAULT_CLOSE_THRESHOLD,
    DEFAULT_HYSTERESIS,
    DEFAULT_MEDIUM_THRESHOLD,
    EventEncoder,
)
from psl_gym.agents.psl_agent import CRITERIA, DEFAULT_FALLBACK, FALLBACKS
from psl_gym.cli.common import (
    CommandError,
    add_env_kwargs_argument,
    check_distinct_datasets,
    seed_argument,
    user_errors,
)
from psl_gym.errors import InputError
from psl_gym.experiments import training
from psl_gym.learners.psl import MAX_PASSES, TARGET_ACCURACY


def print_baseline(args: argparse.Namespace, record: dict[str, Any]) -> None:
    """What a BC or PPO training run did (its agent's ``training`` record), as JSON or text."""
    if args.json:
        print(json.dumps({"out": args.out, "algo": args.algo, **record}, default=str))
        return
    name = args.algo.upper()
    steps = record.get("timesteps")
    if args.algo == "ppo" and steps is not None and steps != args.timesteps:
        print(f"PPO ran {steps} env steps: whole rollouts, at least the {args.timesteps} asked")
    print(f"saved {name} agent to {args.out}")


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


def _number(text: str, within: Any, requirement: str) -> float:
    """``text`` as a float that ``within`` accepts, checked before any training is spent
    (NaN fails every comparison, so ``within`` refuses it too)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:80]!r}") from None
    if not within(value):
        raise argparse.ArgumentTypeError(requirement)
    return value


def fraction_argument(text: str) -> float:
    """A share of the predicted length."""
    return _number(
        text, lambda v: 0 < v <= MAX_FRACTION, f"must be above 0 and at most {MAX_FRACTION:g}"
    )


def switch_cost_argument(text: str) -> float:
    """The score a switch costs in segmenting a composite demonstration."""
    return _number(
        text,
        lambda v: 0 <= v <= MAX_SWITCH_COST,
        f"must be a number from 0 to {MAX_SWITCH_COST:g}",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("datasets", nargs="*", metavar="DATASET_ID", help="Minari dataset ids")
    parser.add_argument("--out", required=True, metavar="FILE", help="where to save the agent")
    parser.add_argument(
        "--algo",
        choices=["psl", "psl-contexts", "bc", "ppo"],
        default="psl",
        help="what to train: PSL (default), two-layer PSL with one context per dataset, "
        "behaviour cloning or PPO (the SB3 baselines)",
    )
    parser.add_argument(
        "--composite",
        nargs="+",
        default=[],
        metavar="DATASET_ID",
        help="psl-contexts: demonstrations of the whole task, which teach the upper layer",
    )
    parser.add_argument("--env", metavar="ENV_ID", help="env the agent is for (required by ppo)")
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed (bc, ppo)")
    parser.add_argument("--timesteps", type=int, default=100_000, help="ppo env steps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (ppo)")
    add_env_kwargs_argument(parser)
    psl = parser.add_argument_group("psl")
    psl.add_argument(
        "--target-accuracy",
        type=float,
        default=TARGET_ACCURACY,
        metavar="FRACTION",
        help="train until a pass predicts this share of the events (the paper: 0.98)",
    )
    psl.add_argument("--max-passes", type=int, default=MAX_PASSES, metavar="N", help="pass limit")
    psl.add_argument("--max-length", type=int, default=None, metavar="N", help="longest body")
    psl.add_argument(
        "--criterion",
        choices=CRITERIA,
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
        "--medium-threshold",
        type=float,
        default=DEFAULT_MEDIUM_THRESHOLD,
        metavar="READING",
        help=f"IR reading from which an obstacle is near (default {DEFAULT_MEDIUM_THRESHOLD:g})",
    )
    psl.add_argument(
        "--close-threshold",
        type=float,
        default=DEFAULT_CLOSE_THRESHOLD,
        metavar="READING",
        help=f"IR reading from which an obstacle is close (default {DEFAULT_CLOSE_THRESHOLD:g})",
    )
    psl.add_argument(
        "--hysteresis",
        type=float,
        default=DEFAULT_HYSTERESIS,
        metavar="MARGIN",
        help="the IR encoder's relative margin (0: plain thresholds); record with the same",
    )
    contexts = parser.add_argument_group("psl-contexts (with every psl option above)")
    contexts.add_argument(
        "--lengths",
        choices=LENGTHS,
        default=None,
        help="the upper layer's segment lengths: each segment's own travel (default) or the "
        "travel from the episode's start (see psl_gym.agents.contexts); needs --composite",
    )
    contexts.add_argument(
        "--fraction",
        type=fraction_argument,
        default=None,
        metavar="SHARE",
        help="share of its predicted length after which a context hands over "
        f"(default {DEFAULT_FRACTION:g}); needs --composite",
    )
    contexts.add_argument(
        "--switch-cost",
        type=switch_cost_argument,
        default=None,
        metavar="SCORE",
        help="the score a switch costs in segmenting the composite demonstrations "
        f"(default {DEFAULT_SWITCH_COST:g}; higher: fewer, longer segments); needs --composite",
    )
    parser.add_argument("--json", action="store_true", help="print the statistics as JSON")


def run(args: argparse.Namespace) -> int:

    if args.algo in ("psl", "psl-contexts", "bc") and not args.datasets:
        raise CommandError(f"--algo {args.algo} needs at least one DATASET_ID")
    if args.algo == "ppo" and not args.env:
        raise CommandError("--algo ppo needs --env ENV_ID")
    if args.algo == "ppo" and args.datasets:  # it would ignore them
        raise CommandError(
            "--algo ppo learns from the env's reward, not from datasets: drop "
            f"{' '.join(args.datasets)} (--algo bc learns from them)"
        )
    check_distinct_datasets([*args.datasets, *args.composite])
    if args.composite and args.algo != "psl-contexts":
        raise CommandError("--composite for --algo psl-contexts only")
    if args.env and args.algo in ("psl-contexts", "bc"):  # they would ignore it
        raise CommandError(f"--env is for --algo psl and ppo, not --algo {args.algo}")
    switching = {  # the two-layer agent's settings given on the command line
        name: getattr(args, name)
        for name in ("lengths", "fraction", "switch_cost")
        if getattr(args, name) is not None
    }
    flags = " and ".join(f"--{name.replace('_', '-')}" for name in switching)
    if args.algo != "psl-contexts" and switching:
        raise CommandError(f"{flags} for --algo psl-contexts only")
    if switching and not args.composite:  # they would change nothing
        raise CommandError(
            f"{flags}: settings of the upper layer, which learns only from composite "
            "demonstrations; name them with --composite DATASET_ID..."
        )
    if args.algo != "ppo" and args.env_kwarg:
        # PSL and BC learn from the datasets, whose spec already fixed the env's arguments
        raise CommandError(f"--env-kwarg is for --algo ppo only, not --algo {args.algo}")
    with user_errors():
        if args.algo == "bc":
            baseline = training.train_bc(args.datasets, args.out, seed=args.seed)
        if args.algo == "ppo":
            baseline = training.train_ppo(
                args.env,
                args.out,
                timesteps=args.timesteps,
                seed=args.seed,
                env_kwargs=dict(args.env_kwarg),
                progress=not args.no_progress,
            )
        if args.algo in ("bc", "ppo"):
            print_baseline(args, baseline.training)
            return 0
        try:
            encoder = EventEncoder(args.medium_threshold, args.close_threshold, args.hysteresis)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        libraries = {  # how every PSL library is trained, one library or one per context
            "encoder": encoder,
            "fallback": args.fallback,
            "target_accuracy": args.target_accuracy,
            "max_passes": args.max_passes,
            "criterion": args.criterion,
            "max_length": args.max_length,
        }
        if args.algo == "psl-contexts":
            from psl_gym.experiments.recognition import train_contexts

            agent = train_contexts(
                args.datasets, args.composite, args.out, **libraries, **switching
            )
            stats = agent.statistics()
            if args.json:
                print(json.dumps({"out": args.out, **stats}, default=str))
            else:
                for name, context_stats in stats["contexts"].items():
                    print(f"context {name}")
                    print(textwrap.indent(format_statistics(context_stats), "  "))
                print(f"upper layer       {stats['upper_size']} hypotheses")
                print(f"saved two-layer PSL agent to {args.out}")
            return 0
        agent = training.train_psl(args.datasets, args.out, env_id=args.env, **libraries)
    stats = agent.statistics()
    if args.json:
        print(json.dumps({"out": args.out, "datasets": args.datasets, **stats}))
    else:
        print(format_statistics(stats))
        print(f"saved PSL agent to {args.out}")
    return 0
