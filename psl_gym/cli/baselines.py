"""Train and compare the Stable-Baselines3 baselines (behaviour cloning, PPO) with PSL per task.

``psl-gym baselines --out DIR`` records teacher demonstrations where none are given
(``--dataset ENV_ID=DATASET_ID``, repeatable), trains PSL, BC and PPO for each task with the full
budget, evaluates each on the protocol's test layouts and writes ``DIR/baselines.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from psl_gym.agents.baseline import require_sb3
from psl_gym.cli.common import episodes_argument, user_errors
from psl_gym.errors import InputError
from psl_gym.experiments.baselines import FULL, QUICK, Budget, baseline_table, teacher_datasets
from psl_gym.experiments.protocol import MAX_RUN_SEED, TASKS
from psl_gym.fileio import write_text_atomic


def _dataset_argument(text: str) -> tuple[str, str]:
    env_id, sep, dataset_id = text.partition("=")
    if not sep or not env_id or not dataset_id:
        raise argparse.ArgumentTypeError(f"expected ENV_ID=DATASET_ID, got {text!r}")
    return env_id, dataset_id


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="baselines", metavar="DIR", help="agents and table")
    parser.add_argument(
        "--tasks", nargs="+", default=list(TASKS), metavar="ENV_ID", help="envs (default: all 4)"
    )
    parser.add_argument(
        "--dataset",
        action="append",
        type=_dataset_argument,
        default=[],
        metavar="ENV_ID=DATASET_ID",
        help="demonstrations for a task (repeatable); tasks without any get teacher recordings",
    )
    parser.add_argument("--quick", action="store_true", help="reproduce's small budget")
    parser.add_argument("--bc-steps", type=int, metavar="N", help="BC gradient steps")
    parser.add_argument("--ppo-timesteps", type=int, metavar="N", help="PPO env steps per task")
    parser.add_argument(
        "--episodes", type=episodes_argument, metavar="N", help="evaluation episodes"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help=f"the run's seed (0..{MAX_RUN_SEED}): demonstration set 0 and test layouts of the "
        "protocol's ranges moved by it, and the training seed",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="record the teacher datasets again"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars or log")


def run(args: argparse.Namespace) -> int:

    given: dict[str, list[str]] = {}
    for env_id, dataset_id in args.dataset:
        given.setdefault(env_id, []).append(dataset_id)
    unknown = sorted(set(given) - set(args.tasks))
    default = QUICK if args.quick else FULL
    budget = Budget(
        default.bc_gradient_steps if args.bc_steps is None else args.bc_steps,
        default.ppo_timesteps if args.ppo_timesteps is None else args.ppo_timesteps,
        default.eval_episodes if args.episodes is None else args.episodes,
    )
    with user_errors():
        if not 0 <= args.seed <= MAX_RUN_SEED:
            raise InputError(f"--seed must be from 0 to {MAX_RUN_SEED}, got {args.seed}")
        if unknown:
            raise InputError(f"--dataset for {unknown} but --tasks is {args.tasks}")
        if min(budget.bc_gradient_steps, budget.ppo_timesteps, budget.eval_episodes) < 1:
            raise InputError(f"--bc-steps, --ppo-timesteps and --episodes must be >= 1: {budget}")
        require_sb3()
        missing = [env_id for env_id in args.tasks if env_id not in given]
        if missing:
            recorded = teacher_datasets(
                missing, seed=args.seed, overwrite=args.overwrite, progress=not args.no_progress
            )
            given.update(recorded)
        table = baseline_table(
            {env_id: given[env_id] for env_id in args.tasks},
            args.out,
            budget=budget,
            seed=args.seed,
            run_seed=args.seed,
            log=None if args.no_progress else lambda text: print(text, flush=True),
        )
    path = Path(args.out) / "baselines.md"
    write_text_atomic(path, f"# PSL against BC and PPO\n\n{table}\n")
    print(table)
    print(f"wrote {path}")
    return 0
