"""The baselines comparison: PSL, behaviour cloning and PPO trained and evaluated per task.

``baseline_table`` trains each method on a task's demonstrations (PPO on the env's reward) and
evaluates it on unseen layouts; ``psl-gym baselines`` and ``psl-gym reproduce`` print it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from psl_gym.agents.baseline import require_sb3
from psl_gym.errors import InputError
from psl_gym.experiments import protocol
from psl_gym.experiments.protocol import TASKS, task_stem
from psl_gym.experiments.training import train_bc, train_ppo, train_psl
from psl_gym.fileio import write_text_atomic


@dataclass(frozen=True)
class Budget:
    """How much each method trains and how many episodes evaluate it."""

    bc_gradient_steps: int
    ppo_timesteps: int
    eval_episodes: int


QUICK = Budget(bc_gradient_steps=1000, ppo_timesteps=30_000, eval_episodes=10)  # reproduce


FULL = Budget(bc_gradient_steps=4000, ppo_timesteps=500_000, eval_episodes=20)  # psl-gym baselines


def first_test_layout(env_id: str, run_seed: int = 0) -> int:
    """The first of set 0's test layouts of a task (an env outside the protocol's tasks: the
    first seed of the test range)."""
    if env_id in TASKS:
        return protocol.layout_seeds(env_id, 0, 1, run_seed)[0]
    return protocol.check_run_seed(run_seed) * protocol.RUN_STRIDE + protocol.SEED_RANGES["test"]


def _timed(train: Any) -> tuple[Any, float]:
    started = time.perf_counter()
    result = train()
    return result, time.perf_counter() - started


def compare_task(
    env_id: str,
    dataset_ids: Sequence[str],
    out_dir: str | os.PathLike,
    *,
    budget: Budget,
    seed: int = 0,
    run_seed: int = 0,
    psl: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate PSL (unless ``psl`` gives its row), BC and PPO on one task.

    Each row: ``method``, ``success_rate``, ``successes``, ``episodes`` (evaluated), ``used``
    (what it learned from, in words), ``seconds`` (training, wall clock on this machine).
    """
    from psl_gym.data.datasets import load_demonstrations
    from psl_gym.experiments.evaluation import evaluate_policy_on_env

    out_dir = Path(out_dir)
    name = task_stem(env_id)
    demos = load_demonstrations(dataset_ids)
    demo_steps = sum(len(episode.actions) for episode in demos.episodes)
    demo_text = f"{len(demos.episodes)} demos ({demo_steps} steps)"
    episodes = budget.eval_episodes

    def row(method: str, agent: Any, used: str, seconds: float) -> dict[str, Any]:
        report = evaluate_policy_on_env(
            env_id, agent, episodes, first_test_layout(env_id, run_seed)
        )
        return {
            "env_id": env_id,
            "method": method,
            "success_rate": report["success_rate"],
            "successes": report["successes"],
            "episodes": episodes,
            "used": used,
            "seconds": seconds,
        }

    rows = []
    if psl is not None:
        rows.append({"env_id": env_id, "method": "PSL", "used": demo_text, **psl})
    else:
        agent, seconds = _timed(
            lambda: train_psl(list(dataset_ids), out_dir / f"{name}.psl.json.gz", env_id=env_id)
        )
        rows.append(row("PSL", agent, demo_text, seconds))
    agent, seconds = _timed(
        lambda: train_bc(
            dataset_ids,
            out_dir / f"{name}.bc.json.gz",
            seed=seed,
            gradient_steps=budget.bc_gradient_steps,
        )
    )
    rows.append(row("BC", agent, demo_text, seconds))
    agent, seconds = _timed(
        lambda: train_ppo(
            env_id, out_dir / f"{name}.ppo.json.gz", timesteps=budget.ppo_timesteps, seed=seed
        )
    )
    rows.append(row("PPO", agent, f"{agent.training['timesteps']} env steps (reward)", seconds))
    return rows


def format_table(rows: Sequence[Mapping[str, Any]], *, budget: Budget) -> str:
    """The markdown comparison: one line per task and method, and the budget it ran with."""
    lines = [
        "| Task | Method | Success | Learned from | Training time |",
        "|------|--------|---------|--------------|---------------|",
    ]
    for r in rows:
        success = f"{100 * r['success_rate']:.0f} % ({r['successes']}/{r['episodes']})"
        lines.append(
            f"| {r['env_id']} | {r['method']} | {success} | {r['used']} | {r['seconds']:.1f} s |"
        )
    lines += [
        "",
        f"BC: {budget.bc_gradient_steps} gradient steps; PPO: {budget.ppo_timesteps} env steps; "
        f"every method evaluated on {budget.eval_episodes} test layouts (demonstration set 0's). "
        f"Training times: wall clock on {os.cpu_count()} cores, dataset reading included.",
    ]
    return "\n".join(lines)


def baseline_table(
    datasets_by_task: Mapping[str, Sequence[str]],
    out_dir: str | os.PathLike,
    *,
    quick: bool = True,
    seed: int = 0,
    psl_rows: Mapping[str, Mapping[str, Any]] | None = None,
    budget: Budget | None = None,
    run_seed: int = 0,
    log: Any = None,
) -> str:
    """PSL, BC and PPO per task (``env_id -> dataset ids``) as a markdown table.

    ``quick``: the small budget ``psl-gym reproduce`` can afford, else the full one of
    ``psl-gym baselines`` (run times: docs/experiments.md). ``psl_rows``: a PSL result already
    measured per env id (``success_rate``, ``successes``, ``episodes``, ``seconds``), so PSL is
    not trained twice.
    ``budget`` overrides ``quick``; evaluation plays set 0's test layouts of the run
    ``run_seed``. Agents and ``baselines.json`` (every row) go to ``out_dir``; ``log(text)``
    hears progress.
    """
    import json

    require_sb3()
    budget = budget or (QUICK if quick else FULL)
    rows: list[dict[str, Any]] = []
    for env_id, dataset_ids in datasets_by_task.items():
        task_rows = compare_task(
            env_id,
            dataset_ids,
            out_dir,
            budget=budget,
            seed=seed,
            run_seed=run_seed,
            psl=(psl_rows or {}).get(env_id),
        )
        rows += task_rows
        if log is not None:
            log(
                f"{env_id}: "
                + ", ".join(
                    f"{r['method']} {100 * r['success_rate']:.0f} % in {r['seconds']:.0f} s"
                    for r in task_rows
                )
            )
    table = format_table(rows, budget=budget)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(out_dir) / "baselines.json", json.dumps(rows, indent=1) + "\n")
    return table


def teacher_datasets(
    tasks: Sequence[str], *, seed: int = 0, overwrite: bool = False, progress: bool = True
) -> dict[str, list[str]]:
    """Record (or reuse) teacher demonstrations at the paper's scale, as ``psl-gym reproduce``
    does (its counts and seeds): ``env_id -> dataset ids``, Task 4 with Tasks 1-3's too.

    Datasets are ``psl-gym/baselines/<task>-v0`` in ``MINARI_DATASETS_PATH``.
    """
    from psl_gym.data.datasets import dataset_exists, load_dataset
    from psl_gym.experiments.protocol import PAPER_SCALE, training_sets
    from psl_gym.experiments.recording import record_dataset

    unknown = sorted(set(tasks) - set(TASKS))
    if unknown:
        raise InputError(f"no teacher demonstrations for {unknown}; pass --dataset ENV_ID=ID")
    needed = TASKS if "KheperaDelivery-v0" in tasks else tasks
    datasets = {}
    for env_id in needed:
        dataset_id = f"psl-gym/baselines/{task_stem(env_id)}-v0"
        wanted = protocol.demonstration_seeds(env_id, 0, PAPER_SCALE.demonstrations[env_id], seed)
        if overwrite or not dataset_exists(dataset_id):
            record_dataset(
                env_id,
                dataset_id,
                episodes=len(wanted),
                seed=wanted[0],
                overwrite=overwrite,
                progress=progress,
            )
        else:  # an interrupted or another run's recording would give other figures
            dataset = load_dataset(dataset_id)
            held = range(dataset.total_episodes)
            seeds = [m.get("seed") for m in dataset.storage.get_episode_metadata(held)]
            if seeds != list(wanted):
                raise InputError(
                    f"dataset {dataset_id!r} holds {len(seeds)} episodes, not the "
                    f"{len(wanted)} teacher demonstrations of seeds {wanted[0]}-{wanted[-1]} "
                    "(an interrupted recording, or another --seed); pass --overwrite to "
                    "record it again"
                )
        datasets[env_id] = dataset_id
    return {env_id: ids for env_id, ids in training_sets(datasets).items() if env_id in tasks}
