"""Train and compare the Stable-Baselines3 baselines (behaviour cloning, PPO) with PSL per task.

``psl-gym baselines --out DIR`` records teacher demonstrations where none are given
(``--dataset ENV_ID=DATASET_ID``, repeatable), trains PSL, BC and PPO for each task with the full
budget, evaluates each on unseen seeds and writes ``DIR/baselines.md``: success rate,
demonstrations or environment steps used, and training time on this machine.

Both baselines are SB3 ``ActorCriticPolicy`` networks that see the same inputs (``StageFeatures``):
the 8 IR readings of the last ``history`` stages (2 s), scaled to [0, 1]. Why these: PSL acts on
its stage history, so a purely reactive network would be handicapped where one IR pattern needs
two behaviours (stopped in front of the cylinder: wait for the hand, or turn after the 1-2 s
pause); a 2 s window lets it time that pause. Raw readings, not PSL's 3 levels, let it find its
own thresholds. The previous action is left out on purpose: with it, BC learns to repeat the last
command (the "copycat" problem of BC on histories) and never leaves a stop. Measured on Task 1
(2026-12-14, 7 teacher demos): 0 % of 10 episodes with it and a 0.4 s window; with a 2 s window
30 % of 20 with it, 50 % without (Task 2: 40 % with, 0.4 s; 70 % without, 2 s).
Context longer than the window is PSL's own strength; that is part of what the table measures.

Files are psl-gym JSON (``psl_gym.fileio``): the policy's tensors as lists of numbers and the
settings to rebuild it. Not SB3's ``.zip``: ``PPO.load`` reads tensors with
``torch.load(weights_only=True)`` but its ``data`` entry holds cloudpickled objects (spaces,
schedules, policy class) that ``save_util.json_to_data`` unpickles, i.e. runs code from the file.

torch and SB3 are imported only when a baseline is trained, loaded or run: the core install and
the CLI do without them (``pip install 'psl-gym[sb3]'`` adds them).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from psl_gym.envs.spaces import (
    DEFAULT_MAX_SPEED,
    IR_MAX_READING,
    NUM_IR_SENSORS,
    action_space,
    check_max_speed,
    native_speeds,
    normalized_action,
    observation_space,
)
from psl_gym.fileio import FileFormatError, read_json, write_json_atomic
from psl_gym.recording import InputError, seed_argument

BASELINE_FILE_FORMAT = "psl-baseline"
BASELINE_FILE_VERSION = 1
ALGOS = ("bc", "ppo")
HISTORY_STAGES = 20  # 2 s of readings: the pause after loading fits in it
NET_ARCH = (64, 64)  # hidden layers of the policy (and PPO's value) network


def require_sb3() -> None:
    """Raise ``InputError`` with the install hint when torch or SB3 is missing."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise InputError(
            f"the SB3 baselines need torch and stable-baselines3 ({exc}); "
            "install them with: pip install 'psl-gym[sb3]'"
        ) from None


@contextlib.contextmanager
def torch_threads(count: int = 1) -> Iterator[None]:
    """Run torch on ``count`` threads: these networks are tiny, threads cost more than they gain
    (and the machine's 2 cores are shared)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


# ------------------------------------------------------------------ inputs


@dataclass(frozen=True)
class StageFeatures:
    """The network input: the readings of the last ``history`` stages / 1023, oldest first;
    zeros before the episode's start.

    >>> features = StageFeatures(history=2)
    >>> stages = features.push(features.empty(1), np.full((1, 8), 1023.0))
    >>> features.flatten(stages).reshape(2, 8).tolist()
    [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]]
    """

    history: int = HISTORY_STAGES

    def __post_init__(self) -> None:
        if not isinstance(self.history, int) or self.history < 1:
            raise ValueError(f"history must be a whole number of stages >= 1, got {self.history!r}")

    @property
    def size(self) -> int:
        return self.history * NUM_IR_SENSORS

    def space(self) -> Any:
        from gymnasium import spaces

        return spaces.Box(0.0, 1.0, shape=(self.size,), dtype=np.float32)

    def empty(self, count: int) -> np.ndarray:
        """The history of ``count`` envs at an episode's start: ``(count, history, 8)`` zeros."""
        return np.zeros((count, self.history, NUM_IR_SENSORS), dtype=np.float32)

    def push(self, stages: np.ndarray, readings: Any) -> np.ndarray:
        """``stages`` with each env's new readings ``(n, 8)`` appended, the oldest dropped."""
        new = np.asarray(readings, np.float32).reshape(len(stages), 1, NUM_IR_SENSORS)
        return np.concatenate([stages[:, 1:], new / IR_MAX_READING], axis=1)

    def flatten(self, stages: np.ndarray) -> np.ndarray:
        return np.clip(stages.reshape(len(stages), -1), 0.0, 1.0)

    def episode(self, observations: Any) -> np.ndarray:
        """The input at every stage of a recorded episode: ``(T, size)`` for ``T`` readings."""
        readings = np.asarray(observations, np.float32) / IR_MAX_READING
        padded = np.concatenate(
            [np.zeros((self.history - 1, NUM_IR_SENSORS), np.float32), readings]
        )
        windows = np.lib.stride_tricks.sliding_window_view(padded, self.history, axis=0)
        return self.flatten(np.ascontiguousarray(windows.transpose(0, 2, 1)))


# ------------------------------------------------------------------ the agent


class BaselineAgent:
    """An SB3 ``ActorCriticPolicy`` over ``StageFeatures``, with SB3's ``predict``.

    ``commands``: for BC, the native speed pairs the demonstrations used; the policy picks one
    (a Discrete action). For PPO ``None``: the policy outputs the normalized action itself.
    """

    def __init__(
        self,
        algo: str,
        policy: Any,
        *,
        features: StageFeatures,
        commands: Sequence[tuple[int, int]] | None,
        max_speed: int = DEFAULT_MAX_SPEED,
        training: dict[str, Any] | None = None,
    ) -> None:
        if algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
        self.algo = algo
        self.policy = policy
        self.features = features
        self.commands = None if commands is None else [tuple(map(int, c)) for c in commands]
        self.max_speed = check_max_speed(max_speed)
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.training = dict(training or {})

    def predict(
        self,
        observation: Any,
        state: np.ndarray | None = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's ``predict``; batched when ``observation`` is ``(n, 8)``; ``state`` carries each
        env's recent readings ``(n, history, 8)``, ``episode_start`` clears them."""
        readings = np.asarray(observation, dtype=np.float32)
        batched = readings.ndim == 2
        readings = readings.reshape(-1, NUM_IR_SENSORS)
        count = len(readings)
        stages = self.features.empty(count) if state is None else np.array(state, np.float32)
        if stages.shape != (count, self.features.history, NUM_IR_SENSORS):
            raise ValueError(f"state of shape {stages.shape} does not fit {count} envs' histories")
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (count,))
            stages[starts] = 0.0
        stages = self.features.push(stages, readings)
        with torch_threads():
            chosen, _ = self.policy.predict(
                self.features.flatten(stages), deterministic=deterministic
            )
        if self.commands is not None:
            speeds = [self.commands[int(index)] for index in np.reshape(chosen, -1)]
        else:
            speeds = [
                native_speeds(action, self.max_speed) for action in np.reshape(chosen, (-1, 2))
            ]
        actions = np.stack([normalized_action(pair, self.max_speed) for pair in speeds])
        return (actions if batched else actions[0]), stages

    # ------------------------------------------------------------------- files

    def save(self, path: str | os.PathLike) -> None:
        """Write the agent as a versioned JSON file (gzip when the name ends in ``.gz``)."""
        tensors = {
            name: {"shape": list(value.shape), "values": value.reshape(-1).tolist()}
            for name, value in self.policy.state_dict().items()
        }
        write_json_atomic(
            path,
            {
                "algo": self.algo,
                "history": self.features.history,
                "net_arch": self.policy.net_arch,  # [widths] or {"pi": [...], "vf": [...]}
                "commands": self.commands,
                "max_speed": self.max_speed,
                "training": self.training,
                "tensors": tensors,
            },
            file_format=BASELINE_FILE_FORMAT,
            version=BASELINE_FILE_VERSION,
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> BaselineAgent:
        """Read a file written by :meth:`save`; raises ``FileFormatError`` naming the problem."""
        document = read_json(
            path, file_format=BASELINE_FILE_FORMAT, versions={BASELINE_FILE_VERSION}
        )
        try:
            require_sb3()
        except InputError as exc:
            raise FileFormatError(path, str(exc)) from None
        import torch

        try:
            features = StageFeatures(int(document["history"]))
            commands = document["commands"]
            policy = make_policy_network(features, commands, document["net_arch"])
            tensors = {
                name: torch.tensor(entry["values"], dtype=torch.float32).reshape(entry["shape"])
                for name, entry in document["tensors"].items()
            }
            policy.load_state_dict(tensors, strict=True)
            return cls(
                document["algo"],
                policy,
                features=features,
                commands=commands,
                max_speed=document["max_speed"],
                training=document["training"],
            )
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            problem = f"damaged baseline agent ({type(exc).__name__}: {exc})"
            raise FileFormatError(path, problem) from None


def make_policy_network(
    features: StageFeatures,
    commands: Sequence[Any] | None,
    net_arch: Sequence[int] | Mapping[str, Sequence[int]] = NET_ARCH,
) -> Any:
    """The SB3 policy both baselines use: Discrete over ``commands`` (BC), else a Box action.

    ``net_arch``: hidden widths, shared by the policy and value networks, or SB3's
    ``{"pi": [...], "vf": [...]}``."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    actions = action_space() if commands is None else spaces.Discrete(len(commands))
    if commands is not None and not commands:
        raise ValueError("a BC policy needs at least one command")
    if isinstance(net_arch, Mapping):
        net_arch = {key: [int(width) for width in net_arch[key]] for key in ("pi", "vf")}
    else:
        net_arch = [int(width) for width in net_arch]
    return ActorCriticPolicy(features.space(), actions, lambda _: 0.0, net_arch=net_arch)


def load_baseline(path: str | os.PathLike) -> BaselineAgent:
    """The loader ``psl_gym.agents.load_agent`` uses for files that are not PSL agents."""
    return BaselineAgent.load(path)


def train_bc(
    dataset_ids: Sequence[str], out: str | os.PathLike, *, seed: int = 0, **opts: Any
) -> BaselineAgent:
    """Behaviour cloning on Minari datasets, saved to ``out``; see ``psl_gym.agents.bc``."""
    require_sb3()
    from psl_gym.agents import bc

    return bc.train_bc(dataset_ids, out, seed=seed, **opts)


def train_ppo(
    env_id: str,
    out: str | os.PathLike,
    *,
    timesteps: int,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    **opts: Any,
) -> BaselineAgent:
    """PPO on the env's reward, saved to ``out``; see :func:`psl_gym.agents.ppo.train_ppo`."""
    require_sb3()
    from psl_gym.agents import ppo

    return ppo.train_ppo(env_id, out, timesteps=timesteps, seed=seed, env_kwargs=env_kwargs, **opts)


# ------------------------------------------------------------------ the comparison

TASKS = ("KheperaLoad-v0", "KheperaCorridor-v0", "KheperaUnload-v0", "KheperaDelivery-v0")
EVALUATION_SEED = 10_000  # as psl-gym reproduce: layouts no demonstration was recorded on


@dataclass(frozen=True)
class Budget:
    """How much each method trains and how many episodes evaluate it."""

    bc_gradient_steps: int
    ppo_timesteps: int
    eval_episodes: int


QUICK = Budget(bc_gradient_steps=1000, ppo_timesteps=30_000, eval_episodes=10)  # reproduce
FULL = Budget(bc_gradient_steps=4000, ppo_timesteps=500_000, eval_episodes=20)  # psl-gym baselines


def task_name(env_id: str) -> str:
    """``KheperaLoad-v0`` -> ``load``: the stem of a task's files and dataset ids."""
    return env_id.removeprefix("Khepera").split("-")[0].lower()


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
    eval_seed: int = EVALUATION_SEED,
    psl: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate PSL (unless ``psl`` gives its row), BC and PPO on one task.

    Each row: ``method``, ``success_rate``, ``successes``, ``episodes`` (evaluated), ``used``
    (what it learned from, in words), ``seconds`` (training, wall clock on this machine).
    """
    from psl_gym.evaluation import evaluate_policy_on_env
    from psl_gym.recording import load_demonstrations
    from psl_gym.training import train_psl

    out_dir = Path(out_dir)
    name = task_name(env_id)
    demos = load_demonstrations(dataset_ids)
    demo_steps = sum(len(episode.actions) for episode in demos.episodes)
    demo_text = f"{len(demos.episodes)} demos ({demo_steps} steps)"
    episodes = budget.eval_episodes

    def row(method: str, agent: Any, used: str, seconds: float) -> dict[str, Any]:
        report = evaluate_policy_on_env(env_id, agent, episodes, eval_seed)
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


def format_table(
    rows: Sequence[Mapping[str, Any]], *, budget: Budget, eval_seed: int = EVALUATION_SEED
) -> str:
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
        f"BC and PPO evaluated on {budget.eval_episodes} unseen seeds from {eval_seed}. "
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
    eval_seed: int = EVALUATION_SEED,
    log: Any = None,
) -> str:
    """PSL, BC and PPO per task (``env_id -> dataset ids``) as a markdown table.

    ``quick``: the small budget ``psl-gym reproduce`` can afford (77 s for the four tasks with
    PSL's rows given, 2026-12-14), else the full one of ``psl-gym baselines`` (PPO about 3.5 min
    a task, 18.5 min for all, PSL and recording included). ``psl_rows``: a PSL result already
    measured per env id (``success_rate``, ``successes``, ``episodes``, ``seconds``), so PSL is
    not trained twice.
    ``budget`` overrides ``quick``; evaluation plays seeds from ``eval_seed``. Agents and
    ``baselines.json`` (every row) go to ``out_dir``; ``log(text)`` hears progress.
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
            eval_seed=eval_seed,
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
    table = format_table(rows, budget=budget, eval_seed=eval_seed)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    (Path(out_dir) / "baselines.json").write_text(json.dumps(rows, indent=1) + "\n")
    return table


def teacher_datasets(
    tasks: Sequence[str], *, seed: int = 0, overwrite: bool = False, progress: bool = True
) -> dict[str, list[str]]:
    """Record (or reuse) teacher demonstrations at the paper's scale, as ``psl-gym reproduce``
    does (its counts and seeds): ``env_id -> dataset ids``, Task 4 with Tasks 1-3's too.

    Datasets are ``psl-baselines/<task>-v0`` in ``MINARI_DATASETS_PATH``.
    """
    from psl_gym.recording import dataset_exists, record_dataset
    from psl_gym.reproduce import DEMO_SEED_STRIDE, PAPER_SCALE, training_sets

    unknown = sorted(set(tasks) - set(TASKS))
    if unknown:
        raise InputError(f"no teacher demonstrations for {unknown}; pass --dataset ENV_ID=ID")
    needed = TASKS if "KheperaDelivery-v0" in tasks else tasks
    datasets = {}
    for env_id in needed:
        dataset_id = f"psl-baselines/{task_name(env_id)}-v0"
        if overwrite or not dataset_exists(dataset_id):
            record_dataset(
                env_id,
                dataset_id,
                episodes=PAPER_SCALE.demonstrations[env_id],
                seed=seed + TASKS.index(env_id) * DEMO_SEED_STRIDE,
                overwrite=overwrite,
                progress=progress,
            )
        datasets[env_id] = dataset_id
    return {env_id: ids for env_id, ids in training_sets(datasets).items() if env_id in tasks}


# ------------------------------------------------------------------ command line


def _dataset_argument(text: str) -> tuple[str, str]:
    env_id, sep, dataset_id = text.partition("=")
    if not sep or not env_id or not dataset_id:
        raise argparse.ArgumentTypeError(f"expected ENV_ID=DATASET_ID, got {text!r}")
    return env_id, dataset_id


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="baselines", metavar="DIR", help="agents and table")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), metavar="ENV_ID")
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
    parser.add_argument("--episodes", type=int, metavar="N", help="evaluation episodes")
    parser.add_argument(
        "--seed", type=seed_argument, default=0, help="seed of demonstrations and training"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="record the teacher datasets again"
    )
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from psl_gym.recording import user_errors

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
            log=None if args.no_progress else lambda text: print(text, flush=True),
        )
    path = Path(args.out) / "baselines.md"
    path.write_text(f"# PSL against BC and PPO\n\n{table}\n")
    print(table)
    print(f"wrote {path}")
    return 0
