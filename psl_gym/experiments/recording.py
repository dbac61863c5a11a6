"""Record demonstrations of an env as a Minari dataset: the scripted teacher or an agent file."""

from __future__ import annotations

from typing import Any

from psl_gym.agents.loading import TEACHER, make_env_and_policy
from psl_gym.data.datasets import DatasetWriter, check_dataset_id
from psl_gym.data.episodes import BeforeEpisode, DeferredInterrupts, run_episode
from psl_gym.errors import InputError, Terminated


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
    any_env: bool = False,
    before_episode: BeforeEpisode | None = None,
) -> Any:
    """Record ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) as a Minari dataset.

    ``agent``: anything :func:`make_policy` takes; an agent drives the env at its own
    ``max_speed`` (``env_kwargs`` may not say otherwise). Returns the ``MinariDataset``.

    Ctrl-C, SIGTERM or SIGHUP takes effect after the current step (never inside a save) and raises
    :class:`RecordingInterrupted`, whose message says what was kept: a new dataset keeps its
    completed episodes; an ``overwrite`` leaves the old dataset as it was and discards the new
    episodes. ``any_env``: let an agent drive an env it was not trained on
    (``loading.check_agent_env``). ``before_episode(env, index, check)`` runs before each
    episode's reset (the real robot: a person places it).
    """
    from tqdm import tqdm

    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {episodes}")
    check_dataset_id(dataset_id)
    with DeferredInterrupts() as interrupts:
        env, policy = make_env_and_policy(env_id, agent, env_kwargs or {}, any_env=any_env)
        try:
            # the dataset's algorithm_name: the teacher's (or policy's) class, or the agent file
            name = f"agent:{agent}" if isinstance(agent, str) and agent != TEACHER else None
            name = name or type(policy).__name__
            writer = DatasetWriter(dataset_id, env, overwrite=overwrite, algorithm_name=name)
            try:
                seeds = range(seed, seed + episodes)
                for index, episode_seed in enumerate(
                    tqdm(seeds, desc=dataset_id, unit="episode", disable=not progress)
                ):
                    interrupts.check()
                    if before_episode is not None:
                        before_episode(env, index, interrupts.check)
                    writer.add(run_episode(env, policy, seed=episode_seed, stop=interrupts.stop))
                interrupts.check()
            except KeyboardInterrupt as interrupt:
                writer.close(commit=False)
                message = writer.interruption_message()
                if isinstance(interrupt, Terminated):
                    terminated = RecordingTerminated(message)
                    terminated.signum = interrupt.signum  # SIGTERM or SIGHUP, for the exit status
                    raise terminated from None
                raise RecordingInterrupted(message) from None
            except BaseException:
                writer.close(commit=False)
                raise
            writer.close()
        finally:
            env.close()
    return writer.dataset


class RecordingInterrupted(KeyboardInterrupt):
    """A recording stopped by Ctrl-C, SIGTERM or SIGHUP; the message says what the dataset kept."""


class RecordingTerminated(RecordingInterrupted, Terminated):
    """A recording stopped by SIGTERM or SIGHUP."""
