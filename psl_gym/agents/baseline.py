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
command (the "copycat" problem of BC on histories) and never leaves a stop
(docs/experiments.md, 2026-12-14).
Context longer than the window is PSL's own strength; that is part of what the table measures.

Files are psl-gym JSON (``psl_gym.fileio``, one file per agent, written atomically): the
settings to rebuild the policy, and its tensors as one safetensors blob (base64 text in the
``safetensors`` field; version 1 files, which hold them as lists of numbers, still load). Raw
float32 bytes take about a quarter of the room of the numbers written out as JSON text, and
safetensors is the format other tools read weights in (``safetensors.torch.load``). Not SB3's
``.zip``: ``PPO.load`` reads tensors with ``torch.load(weights_only=True)`` but its ``data``
entry holds cloudpickled objects (spaces, schedules, policy class) that
``save_util.json_to_data`` unpickles, i.e. runs code from the file. Loading refuses weights
that are not finite and commands that are not speed pairs the robot can drive.

torch and SB3 are imported only when a baseline is trained, loaded or run: the core install and
the CLI do without them (``pip install 'psl-gym[sb3]'`` adds them).
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from psl_gym.agents.agent_json import env_ids_from_json
from psl_gym.envs.khepera import (
    DEFAULT_MAX_SPEED,
    IR_MAX_READING,
    NUM_IR_SENSORS,
    check_max_speed,
    native_speeds,
    normalized_action,
)
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.errors import FileFormatError, InputError
from psl_gym.fileio import read_json, short_repr, write_json_atomic

BASELINE_FILE_FORMAT = "psl-baseline"
BASELINE_FILE_VERSION = 2  # 2: tensors as a safetensors blob; 1: lists of numbers
ALGOS = ("bc", "ppo")
HISTORY_STAGES = 20  # 2 s of readings: the pause after loading fits in it
MAX_HISTORY_STAGES = 600  # 60 s of readings: far beyond any task's needs, and bounded
MAX_LAYERS, MAX_WIDTH = 8, 4096  # the largest network a file may ask for
NET_ARCH = (64, 64)  # hidden layers of the policy (and PPO's value) network


def require_sb3() -> None:
    """Raise ``InputError`` with the install hint when torch or SB3 is missing."""
    try:
        import safetensors  # noqa: F401
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise InputError(
            f"the SB3 baselines need torch, stable-baselines3 and safetensors ({exc}); "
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
        if (
            not isinstance(self.history, int)
            or isinstance(self.history, bool)
            or not 1 <= self.history <= MAX_HISTORY_STAGES
        ):
            raise ValueError(
                f"history must be a whole number of stages from 1 to {MAX_HISTORY_STAGES}, "
                f"got {self.history!r}"
            )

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

    def advance(
        self, observation: Any, state: np.ndarray | None, episode_start: Any
    ) -> tuple[np.ndarray, bool]:
        """SB3's ``predict`` inputs to the recent readings of each env after this stage
        ``(n, history, 8)`` (``state`` is not changed; ``episode_start`` clears an env's), and
        whether ``observation`` was batched ``(n, 8)``. ``ValueError`` for a NaN or infinite
        reading or a ``state`` that does not fit."""
        readings = np.asarray(observation, dtype=np.float32)
        batched = readings.ndim == 2
        readings = readings.reshape(-1, NUM_IR_SENSORS)
        if not np.all(np.isfinite(readings)):  # torch would fail on it with an obscure error
            raise ValueError(f"IR readings must be finite, got {observation!r}")
        count = len(readings)
        stages = self.empty(count) if state is None else np.array(state, np.float32)
        if stages.shape != (count, self.history, NUM_IR_SENSORS):
            raise ValueError(f"state of shape {stages.shape} does not fit {count} envs' histories")
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (count,))
            stages[starts] = 0.0
        return self.push(stages, readings), batched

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


def demonstration_arrays(
    demos: Any, features: StageFeatures
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Inputs ``(N, features.size)``, command indices ``(N,)`` and the commands, over every
    stage of every episode (the input at stage t sees the readings up to t)."""
    speeds_per_episode = [
        [native_speeds(action, speed) for action in episode.actions]
        for episode, speed in zip(demos.episodes, demos.max_speeds, strict=True)
    ]
    commands = sorted({pair for speeds in speeds_per_episode for pair in speeds})
    index = {pair: i for i, pair in enumerate(commands)}
    inputs, targets = [], []
    for episode, speeds in zip(demos.episodes, speeds_per_episode, strict=True):
        if not speeds:
            continue
        inputs.append(features.episode(np.asarray(episode.observations)[: len(speeds)]))
        targets.append(np.array([index[pair] for pair in speeds], dtype=np.int64))
    if not inputs:
        raise InputError("the demonstrations have no steps to learn from")
    return np.concatenate(inputs), np.concatenate(targets), commands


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
        self.max_speed = check_max_speed(max_speed)
        self.commands = None if commands is None else check_commands(commands, self.max_speed)
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.training = dict(training or {})

    @property
    def env_ids(self) -> list[str]:
        """The envs the agent learned on: BC's demonstrations' envs, PPO's env."""
        if "env_ids" in self.training:
            return list(self.training["env_ids"])
        return [self.training["env_id"]] if "env_id" in self.training else []

    def predict(
        self,
        observation: Any,
        state: np.ndarray | None = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's ``predict``; batched when ``observation`` is ``(n, 8)``; ``state`` carries each
        env's recent readings ``(n, history, 8)``, ``episode_start`` clears them."""
        stages, batched = self.features.advance(observation, state, episode_start)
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
        """Write the agent as a versioned JSON file (gzip when the name ends in ``.gz``);
        ``ValueError``, and nothing written, for training figures :meth:`load` would refuse."""
        from safetensors.torch import save

        _training_from_json(self.training)
        tensors = {
            name: value.detach().cpu().contiguous()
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
                "safetensors": base64.b64encode(save(tensors)).decode("ascii"),
            },
            file_format=BASELINE_FILE_FORMAT,
            version=BASELINE_FILE_VERSION,
        )

    @classmethod
    def load(cls, path: str | os.PathLike, document: Any = None) -> BaselineAgent:
        """Read a file written by :meth:`save`; raises ``FileFormatError`` naming the problem.

        ``document``: the file's JSON value where the caller has read it already.
        """
        document = read_json(
            path,
            file_format=BASELINE_FILE_FORMAT,
            versions={1, BASELINE_FILE_VERSION},
            document=document,
        )
        try:
            require_sb3()
        except InputError as exc:
            raise FileFormatError(path, str(exc)) from None
        from safetensors import SafetensorError

        try:
            features = StageFeatures(document["history"])
            commands = document["commands"]
            if commands is not None:
                commands = check_commands(commands, check_max_speed(document["max_speed"]))
            policy = make_policy_network(features, commands, document["net_arch"])
            policy.load_state_dict(_read_tensors(document), strict=True)
            return cls(
                document["algo"],
                policy,
                features=features,
                commands=commands,
                max_speed=document["max_speed"],
                training=_training_from_json(document["training"]),
            )
        except (
            KeyError,
            TypeError,
            ValueError,  # binascii.Error (bad base64) is one
            RuntimeError,
            AttributeError,
            SafetensorError,
        ) as exc:
            problem = f"damaged baseline agent ({type(exc).__name__}: {exc})"
            raise FileFormatError(path, problem) from None


def _training_from_json(training: Any) -> dict[str, Any] | None:
    """A file's training figures, if the env ids in them are strings: ``env_ids`` hands them
    to evaluate and benchmark, which would fail on anything else far from the file."""
    if training is None:
        return None
    if not isinstance(training, dict):
        raise ValueError(f"'training' must be an object, got {short_repr(training)}")
    if "env_ids" in training:
        env_ids_from_json(training["env_ids"])
    if "env_id" in training and not isinstance(training["env_id"], str):
        raise ValueError(f"'env_id' must be a string, got {short_repr(training['env_id'])}")
    return training


def _read_tensors(document: Mapping[str, Any]) -> dict[str, Any]:
    """The policy's tensors from a file's document (version 2: safetensors; 1: number lists),
    as float32; ``ValueError`` for tensors that are not floating point or not finite."""
    import torch
    from safetensors.torch import load

    if document["version"] == 1:
        tensors = {
            name: torch.tensor(entry["values"], dtype=torch.float32).reshape(entry["shape"])
            for name, entry in document["tensors"].items()
        }
    else:
        blob = document["safetensors"]
        if not isinstance(blob, str):
            raise TypeError(f"safetensors must be base64 text, got {type(blob).__name__}")
        try:
            tensors = load(base64.b64decode(blob, validate=True))
        except binascii.Error as exc:
            raise ValueError(f"safetensors is not base64 ({exc})") from None
    for name, tensor in tensors.items():
        if not tensor.is_floating_point():
            raise ValueError(f"tensor {name} holds {tensor.dtype}, not floating point numbers")
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"tensor {name} holds weights that are not finite (inf or NaN)")
    return {name: tensor.to(torch.float32) for name, tensor in tensors.items()}


def check_commands(commands: Any, max_speed: int) -> list[tuple[int, int]]:
    """``commands`` as a list of ``(left, right)`` native speeds, each a whole number within
    ``±max_speed``; ``ValueError`` naming the first that is not.

    >>> check_commands([[0, 0], (10, -10)], 20)
    [(0, 0), (10, -10)]
    """
    checked = []
    for command in commands:
        if (
            not isinstance(command, list | tuple)
            or len(command) != 2
            or not all(
                isinstance(v, int | np.integer) and not isinstance(v, bool) and abs(v) <= max_speed
                for v in command
            )
        ):
            raise ValueError(
                f"command {command!r} is not a pair of whole native speeds within "
                f"±{max_speed} (the agent's max_speed)"
            )
        checked.append((int(command[0]), int(command[1])))
    return checked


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
        layers = [*net_arch["pi"], *net_arch["vf"]]
    else:
        net_arch = [int(width) for width in net_arch]
        layers = net_arch
    # a file names the network's size: bound it before anything is allocated
    if len(layers) > 2 * MAX_LAYERS or not all(1 <= width <= MAX_WIDTH for width in layers):
        raise ValueError(f"net_arch must be at most {MAX_LAYERS} layers of 1..{MAX_WIDTH} units")
    return ActorCriticPolicy(features.space(), actions, lambda _: 0.0, net_arch=net_arch)


def load_baseline(path: str | os.PathLike, document: Any = None) -> BaselineAgent:
    """The loader ``psl_gym.agents.load_agent`` uses for files that are not PSL agents."""
    return BaselineAgent.load(path, document)


# ------------------------------------------------------------------ the comparison
