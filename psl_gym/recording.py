"""Record demonstrations of an env as a Minari dataset (scripted teacher or an agent file).

Each episode is saved as soon as it ends, so Ctrl-C keeps every completed episode. The dataset
carries the env's spec, so ``minari.load_dataset(ID).recover_environment()`` rebuilds the env.
Datasets live under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from psl_gym.envs.spaces import DEFAULT_MAX_SPEED, action_space, observation_space

TEACHER = "teacher"


class InputError(ValueError):
    """A dataset, env id or agent the user named that cannot be used; the message says why."""


# ------------------------------------------------------------------ envs and policies


def make_env(env_id: str, **env_kwargs: Any) -> Any:
    """``gym.make(env_id, **env_kwargs)`` with psl-gym's envs registered and clear errors."""
    import gymnasium as gym

    import psl_gym  # noqa: F401  (registers the envs)

    try:
        return gym.make(env_id, **env_kwargs)
    except gym.error.Error as exc:
        raise InputError(f"unknown env id {env_id!r} ({exc})") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{env_id} does not take env kwargs {env_kwargs!r}: {exc}") from None


def make_policy(agent: Any, env: Any) -> Any:
    """The policy that ``agent`` names: ``"teacher"`` (the scripted teacher of ``env``), an agent
    file, a factory called as ``agent(env)`` (e.g. a teacher class), or a policy object (anything
    with SB3's ``predict``), returned as it is."""
    if not isinstance(agent, str):
        return agent(env) if isinstance(agent, type) or not hasattr(agent, "predict") else agent
    if agent == TEACHER:
        from psl_gym.agents.teachers import make_teacher

        return make_teacher(env)
    from psl_gym.agents import load_agent
    from psl_gym.fileio import FileFormatError

    try:
        return load_agent(agent)
    except FileFormatError as exc:
        raise InputError(f"cannot load agent: {exc}") from None


def make_env_and_policy(env_id: str, policy: Any, env_kwargs: dict[str, Any]) -> tuple[Any, Any]:
    """The env and the policy (anything :func:`make_policy` takes), the env at the agent's
    ``max_speed`` (its actions are fractions of it); ``InputError`` for a mismatch."""
    if isinstance(policy, str) and policy != TEACHER:
        policy = make_policy(policy, env=None)  # an agent file: its max_speed decides the env's
    kwargs = dict(env_kwargs)
    is_policy = hasattr(policy, "predict") and not isinstance(policy, str | type)
    agent_speed = getattr(policy, "max_speed", None) if is_policy else None
    if agent_speed is not None and kwargs.setdefault("max_speed", agent_speed) != agent_speed:
        raise InputError(
            f"the agent was trained at max_speed={agent_speed}, not {kwargs['max_speed']}"
        )
    env = make_env(env_id, **kwargs)
    try:
        policy = make_policy(policy, env)
        for kind in ("observation_space", "action_space"):
            mine, theirs = getattr(policy, kind, None), getattr(env, kind)
            if mine is not None and mine != theirs:
                raise InputError(f"the agent's {kind} {mine} differs from {env_id}'s {theirs}")
    except BaseException:  # e.g. no teacher for this env: the env (a serial port) is closed
        env.close()
        raise
    return env, policy


MAX_SEED = 2**32 - 1  # numpy's legacy seeding (SB3 uses it) takes no more


def seed_argument(text: str) -> int:
    """argparse type of ``--seed``: a whole number 0..2**32 - 1 (gymnasium and numpy refuse a
    negative seed, with a traceback, only once the work has begun)."""
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if not 0 <= seed <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is a whole number from 0 to {MAX_SEED}: {text!r}")
    return seed


def env_kwarg(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (value as JSON when it is JSON, else a string) for argparse."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


# ------------------------------------------------------------------ one episode


def _stack_infos(infos: Sequence[dict]) -> dict[str, Any]:
    """Per-step info dicts -> one dict of arrays (Minari's layout), nested dicts kept nested.

    Keys whose values are not numbers, strings or arrays of numbers (e.g. None) are dropped.
    """
    stacked: dict[str, Any] = {}
    for key in infos[0]:
        values = [info.get(key) for info in infos]
        if all(isinstance(value, dict) for value in values):
            stacked[key] = _stack_infos(values)
        elif all(isinstance(value, str) for value in values):
            stacked[key] = list(values)  # h5py stores a list of str as UTF-8 strings
        else:
            with contextlib.suppress(TypeError, ValueError):
                array = np.asarray(values)
                if array.dtype.kind in "biuf":
                    stacked[key] = array
    return stacked


@dataclass
class EpisodeRecorder:
    """The data of one episode as it is played: ``T + 1`` observations and infos, ``T`` steps."""

    seed: int | None = None
    observations: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminations: list[bool] = field(default_factory=list)
    truncations: list[bool] = field(default_factory=list)
    infos: list[dict] = field(default_factory=list)

    def start(self, observation: Any, info: dict) -> None:
        self.observations.append(np.asarray(observation, dtype=np.float32))
        self.infos.append(dict(info))

    def add_step(
        self,
        action: Any,
        observation: Any,
        reward: float,
        terminated: bool,
        truncated: bool,
        info: dict,
    ) -> None:
        self.actions.append(np.asarray(action, dtype=np.float32))
        self.observations.append(np.asarray(observation, dtype=np.float32))
        self.rewards.append(float(reward))
        self.terminations.append(bool(terminated))
        self.truncations.append(bool(truncated))
        self.infos.append(dict(info))

    def __len__(self) -> int:
        return len(self.actions)

    def to_buffer(self) -> Any:
        """A Minari ``EpisodeBuffer`` of the arrays (no jax needed)."""
        from minari.data_collector.episode_buffer import EpisodeBuffer

        return EpisodeBuffer(
            seed=self.seed,
            observations=np.stack(self.observations),
            actions=np.stack(self.actions).reshape(len(self.actions), -1),
            rewards=list(self.rewards),
            terminations=list(self.terminations),
            truncations=list(self.truncations),
            infos=_stack_infos(self.infos),
        )


def run_episode(
    env: Any,
    policy: Any,
    *,
    seed: int | None,
    deterministic: bool = False,
    stop: Callable[[dict], bool] | None = None,
) -> EpisodeRecorder:
    """Play one episode of ``policy`` (SB3-style ``predict``) and return its data.

    ``deterministic`` goes to ``predict``: recordings keep it False, so a teacher that makes
    occasional mistakes makes them; evaluation sets it True, as SB3's ``evaluate_policy`` does.
    ``stop(info)`` may end the episode early (evaluation stops robots that are stuck).
    """
    if hasattr(policy, "reset"):
        policy.reset()
    recorder = EpisodeRecorder(seed=seed)
    observation, info = env.reset(seed=seed)
    recorder.start(observation, info)
    state, episode_start = None, np.ones((1,), dtype=bool)
    done = False
    while not done:
        action, state = policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        episode_start = np.zeros((1,), dtype=bool)
        observation, reward, terminated, truncated, info = env.step(action)
        recorder.add_step(action, observation, reward, terminated, truncated, info)
        done = terminated or truncated or (stop is not None and stop(info))
    return recorder


# ------------------------------------------------------------------ datasets


def check_dataset_id(dataset_id: str) -> str:
    """Minari ids are ``(namespace/)name-vN``; refuse others before any work is done."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):
        raise InputError(
            f"bad dataset id {dataset_id!r}: Minari ids look like 'name-v0' or 'namespace/name-v0'"
        ) from None
    return dataset_id


def dataset_exists(dataset_id: str) -> bool:
    from minari.storage.datasets_root_dir import get_dataset_path

    return get_dataset_path(check_dataset_id(dataset_id)).exists()


class DatasetWriter:
    """Saves episodes to a Minari dataset one at a time; creates it with the first episode."""

    def __init__(
        self,
        dataset_id: str,
        env: Any,
        *,
        overwrite: bool = False,
        append: bool = False,
        algorithm_name: str = "scripted-teacher",
        description: str = "psl-gym demonstrations",
    ) -> None:
        """``append``: add to an existing dataset of the same env instead of refusing it."""
        self.dataset_id = check_dataset_id(dataset_id)
        self.env = env
        self.algorithm_name = algorithm_name
        self.description = description
        self.dataset: Any = None
        self.episodes = 0  # added by this writer
        if dataset_exists(dataset_id) and append:
            self.dataset = load_dataset(dataset_id)
            check_dataset_env(self.dataset, env)
            # The dataset's spec says how its normalized actions map to wheel speeds.
            recorded, speed = (
                dataset_max_speed(self.dataset),
                getattr(env.unwrapped, "max_speed", None),
            )
            if speed is not None and speed != recorded:
                raise InputError(
                    f"dataset {dataset_id!r} was recorded at max_speed={recorded}, not {speed}: "
                    "its actions would stand for other wheel speeds"
                )
        elif dataset_exists(dataset_id) and not overwrite:
            raise InputError(
                f"dataset {dataset_id!r} already exists (pass --overwrite to replace it)"
            )

    def add(self, recorder: EpisodeRecorder) -> None:
        buffer = recorder.to_buffer()
        if self.dataset is None:
            self.dataset = self._create(buffer)
        else:
            self.dataset.update_dataset_from_buffer([buffer])
        self.episodes += 1

    def _create(self, buffer: Any) -> Any:
        from minari import create_dataset_from_buffers
        from minari.storage.datasets_root_dir import get_dataset_path

        path = get_dataset_path(self.dataset_id)
        if path.exists():  # --overwrite: the old dataset goes only once a new episode exists
            shutil.rmtree(path)
        with warnings.catch_warnings():
            # psl-gym has no author e-mail or code permalink to give.
            warnings.filterwarnings("ignore", message=r"`(author|author_email|code_permalink)`")
            return create_dataset_from_buffers(
                self.dataset_id,
                [buffer],
                env=self.env,
                eval_env=self.env.spec,
                algorithm_name=self.algorithm_name,
                description=self.description,
            )


def record_dataset(
    env_id: str,
    dataset_id: str,
    *,
    episodes: int,
    seed: int = 0,
    agent: Any = TEACHER,
    env_kwargs: dict[str, Any] | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> Any:
    """Record ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) as a Minari dataset.

    ``agent``: anything :func:`make_policy` takes; an agent drives the env at its own
    ``max_speed`` (``env_kwargs`` may not say otherwise). Returns the ``MinariDataset``. On Ctrl-C
    the completed episodes stay saved and ``KeyboardInterrupt`` propagates.
    """
    from tqdm import tqdm

    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {episodes}")
    check_dataset_id(dataset_id)
    env, policy = make_env_and_policy(env_id, agent, env_kwargs or {})
    try:
        name = "scripted-teacher" if agent == TEACHER else f"agent:{agent}"
        if not isinstance(agent, str):
            name = type(policy).__name__
        writer = DatasetWriter(dataset_id, env, overwrite=overwrite, algorithm_name=name)
        for index in tqdm(range(episodes), desc=dataset_id, unit="episode", disable=not progress):
            writer.add(run_episode(env, policy, seed=seed + index))
    finally:
        env.close()
    return writer.dataset


@dataclass
class Demonstrations:
    """Episodes of one or more datasets, with the robot settings they were recorded with."""

    episodes: list[Any]  # minari EpisodeData
    max_speeds: list[int]  # per episode: the recording env's max_speed (native units)
    env_ids: list[str]  # the datasets' envs, each once, in order
    observation_space: Any
    action_space: Any

    @property
    def max_speed(self) -> int:
        return max(self.max_speeds)


def load_dataset(dataset_id: str) -> Any:
    """``minari.load_dataset`` with a clear error for a missing or unreadable dataset."""
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    check_dataset_id(dataset_id)
    try:
        return minari.load_dataset(dataset_id)
    except FileNotFoundError:
        raise InputError(
            f"no dataset {dataset_id!r} in {get_dataset_path()} (set MINARI_DATASETS_PATH, "
            "or record one with 'psl-gym record')"
        ) from None
    except (ValueError, OSError, KeyError, AssertionError) as exc:
        raise InputError(f"dataset {dataset_id!r} cannot be read: {exc}") from None


def dataset_env_id(dataset: Any) -> str | None:
    return None if dataset.env_spec is None else dataset.env_spec.id


def dataset_max_speed(dataset: Any) -> int:
    """The ``max_speed`` (native units) of the env the dataset was recorded on."""
    kwargs = {} if dataset.env_spec is None else dataset.env_spec.kwargs
    return int(kwargs.get("max_speed", DEFAULT_MAX_SPEED))


def check_dataset_spaces(dataset: Any, observation: Any, action: Any, against: str) -> None:
    """Refuse a dataset whose spaces differ from ``against``'s (an env or agent)."""
    for kind, mine, theirs in (
        ("observation", dataset.observation_space, observation),
        ("action", dataset.action_space, action),
    ):
        if mine != theirs:
            raise InputError(
                f"dataset {dataset.spec.dataset_id!r} (recorded on {dataset_env_id(dataset)}) "
                f"has {kind} space {mine}, but {against} has {theirs}"
            )


def check_dataset_env(dataset: Any, env: Any) -> None:
    """Refuse a dataset recorded on another env id or with other spaces than ``env``."""
    env_id = env.spec.id if env.spec is not None else None
    if dataset_env_id(dataset) != env_id:
        raise InputError(
            f"dataset {dataset.spec.dataset_id!r} was recorded on {dataset_env_id(dataset)}, "
            f"not on {env_id}"
        )
    check_dataset_spaces(dataset, env.observation_space, env.action_space, env_id)


def load_demonstrations(dataset_ids: Sequence[str]) -> Demonstrations:
    """Every episode of the datasets; all must have the Khepera spaces of psl-gym."""
    if not dataset_ids:
        raise InputError("no dataset given")
    episodes: list[Any] = []
    max_speeds: list[int] = []
    env_ids: list[str] = []
    for dataset_id in dataset_ids:
        dataset = load_dataset(dataset_id)
        check_dataset_spaces(dataset, observation_space(), action_space(), "the Khepera II")
        new = list(dataset.iterate_episodes())
        if not new:
            raise InputError(f"dataset {dataset_id!r} has no episodes")
        episodes += new
        max_speeds += [dataset_max_speed(dataset)] * len(new)
        env_id = dataset_env_id(dataset)
        if env_id is not None and env_id not in env_ids:
            env_ids.append(env_id)
    return Demonstrations(episodes, max_speeds, env_ids, observation_space(), action_space())


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn bad user input into the CLI's ``CommandError`` (message, no traceback): a bad
    dataset, env or agent file, an output path that cannot be written (``OSError``), a serial
    port with no robot that answers (``KheperaError``; the env has stopped the motors)."""
    from psl_gym.cli import CommandError
    from psl_gym.envs.hardware.protocol import KheperaError
    from psl_gym.fileio import FileFormatError

    try:
        yield
    except (InputError, FileFormatError, OSError, KheperaError) as exc:
        raise CommandError(str(exc)) from None


# ------------------------------------------------------------------ command line


def add_env_kwargs_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env-kwarg",
        action="append",
        type=env_kwarg,
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the env (value parsed as JSON if possible); repeatable",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env_id", metavar="ENV_ID", help="e.g. KheperaLoad-v0")
    parser.add_argument("--episodes", type=int, required=True, help="episodes to record")
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed of the first episode")
    parser.add_argument("--dataset", required=True, metavar="ID", help="Minari id, e.g. load-v0")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument(
        "--agent", default=TEACHER, metavar="teacher|FILE", help="who drives (default: teacher)"
    )
    add_env_kwargs_argument(parser)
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
                env_kwargs=dict(args.env_kwarg),
                overwrite=args.overwrite,
                progress=not args.no_progress,
            )
        except KeyboardInterrupt:
            if dataset_exists(args.dataset):
                kept = load_dataset(args.dataset).total_episodes
                print(f"interrupted: dataset {args.dataset!r} keeps {kept} completed episodes")
            raise
    print(
        f"recorded {dataset.total_episodes} episodes ({dataset.total_steps} steps) of "
        f"{args.env_id} as dataset {args.dataset!r}"
    )
    return 0
