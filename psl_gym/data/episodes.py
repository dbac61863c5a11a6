"""One episode of a policy in an env, and its data as Minari stores it.

``run_episode`` plays any policy with Stable-Baselines3's ``predict``; ``EpisodeRecorder`` keeps
the ``T + 1`` observations and infos and ``T`` steps and turns them into a Minari buffer;
``DeferredInterrupts`` makes Ctrl-C, SIGTERM and SIGHUP take effect only where it is safe.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from psl_gym.errors import HANGUP, TERMINATING_SIGNALS, interrupt_for, leave_a_lost_terminal

# Called before each episode's reset with the env, the episode's index and a ``check()`` that
# raises a deferred Ctrl-C: where a person places the robot by hand (the real one), they do it
# then.
BeforeEpisode = Callable[[Any, int, Callable[[], None]], None]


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


class DeferredInterrupts:
    """While active, SIGINT (Ctrl-C), SIGTERM and SIGHUP only set :attr:`interrupted`;
    :meth:`check` raises ``KeyboardInterrupt`` at a point where that is safe.

    Python raises ``KeyboardInterrupt`` wherever it happens to be, inside a file being saved or
    inside a destructor, where the exception is lost ("Exception ignored in ...") and the work
    goes on. Here the signal is never lost: it is raised at the next :meth:`check` (recording
    checks after every step), or when the block ends. A signal the process ignores (a background
    job's SIGINT) stays ignored; outside the main thread (where no handler can be set) it does
    nothing.
    """

    SIGNALS = (signal.SIGINT, *TERMINATING_SIGNALS)

    def __init__(self) -> None:
        self.interrupted = False
        self.signum: int | None = None  # the first signal that came
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.interrupted = True
        self.signum = self.signum or signum
        if signum == HANGUP:
            leave_a_lost_terminal()  # the step goes on, and must not write to a dead terminal

    # Tells a handler that chains to this one (KheperaSerial-v0's signal hooks) not to raise
    # mid-step: this one raises at the next check.
    _handle.defers_interrupts = True  # type: ignore[attr-defined]

    def __enter__(self) -> DeferredInterrupts:
        if threading.current_thread() is threading.main_thread():
            for number in self.SIGNALS:
                if signal.getsignal(number) is not signal.SIG_IGN:  # ignored stays ignored
                    self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, kind: Any, error: Any, traceback: Any) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
        self._previous = {}
        if self.interrupted and kind is None:
            raise interrupt_for(self.signum or signal.SIGINT)

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` (``Terminated`` for SIGTERM, SIGHUP) if a signal came."""
        if self.interrupted:
            raise interrupt_for(self.signum or signal.SIGINT)

    def stop(self, info: dict) -> bool:
        """For :func:`run_episode`'s ``stop``: checks after each step, never stops itself."""
        self.check()
        return False
