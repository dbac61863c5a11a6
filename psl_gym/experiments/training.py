"""Training agents on recorded demonstrations: PSL (one entry point), and the SB3 baselines.

:func:`fit_psl` is how every part of psl-gym trains a PSL agent: it builds the agent for the
demonstrations' robot and trains it to the paper's criterion (passes until one predicts 98 % of
the demonstrated events). :func:`train_psl` does the same from dataset ids and saves the agent.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from psl_gym.agents.baseline import BaselineAgent, require_sb3
from psl_gym.agents.encoding import Event, EventEncoder
from psl_gym.agents.psl_agent import DEFAULT_FALLBACK, PSLAgent, demonstration_events
from psl_gym.data.datasets import (
    Demonstrations,
    check_dataset_spaces,
    load_dataset,
    load_demonstrations,
)
from psl_gym.envs.registration import make_env
from psl_gym.errors import InputError
from psl_gym.learners import PSL
from psl_gym.learners.psl import MAX_PASSES, TARGET_ACCURACY


def fit_psl(
    demos: Demonstrations,
    *,
    sequences: Sequence[Sequence[Event]] | None = None,
    encoder: EventEncoder | None = None,
    target_accuracy: float = TARGET_ACCURACY,
    max_passes: int = MAX_PASSES,
    max_length: int | None = None,
    criterion: str = "events",
    fallback: str = DEFAULT_FALLBACK,
) -> PSLAgent:
    """A PSL agent for ``demos``'s robot, trained to criterion on ``sequences`` (default: every
    episode of ``demos``, encoded by ``encoder``; each episode its own sequence)."""
    agent = PSLAgent(
        PSL(max_length=max_length),
        encoder=encoder,
        max_speed=demos.max_speed,
        env_ids=demos.env_ids,
        observation_space=demos.observation_space,
        action_space=demos.action_space,
        fallback=fallback,
    )
    if sequences is None:
        sequences = demonstration_events(demos, agent.encoder)
    agent.fit(
        sequences, target_accuracy=target_accuracy, max_passes=max_passes, criterion=criterion
    )
    agent.training["episodes"] = len(sequences)
    return agent


PSL_OPTIONS = ("target_accuracy", "max_passes", "max_length", "criterion")  # checked below


def check_psl_options(
    *,
    target_accuracy: float = TARGET_ACCURACY,
    max_passes: int = MAX_PASSES,
    max_length: int | None = None,
    criterion: str = "events",
    fallback: str = DEFAULT_FALLBACK,
) -> None:
    """``InputError`` for a PSL training option that would fail, before any dataset is read
    (for one library and for every context's)."""
    if not 0 < target_accuracy <= 1:  # also refuses NaN
        raise InputError(f"the target accuracy must be in (0, 1], got {target_accuracy}")
    try:  # a dry run on no data checks the max length, fallback, criterion and pass limit
        PSLAgent(PSL(max_length=max_length), fallback=fallback).fit(
            [], max_passes=max_passes, criterion=criterion
        )
    except ValueError as exc:
        raise InputError(str(exc)) from None


def train_psl(
    dataset_ids: Sequence[str],
    out: str | os.PathLike | None = None,
    *,
    env_id: str | None = None,
    encoder: EventEncoder | None = None,
    target_accuracy: float = TARGET_ACCURACY,
    max_passes: int = MAX_PASSES,
    max_length: int | None = None,
    criterion: str = "events",
    fallback: str = DEFAULT_FALLBACK,
) -> PSLAgent:
    """:func:`fit_psl` on every episode of the Minari datasets, saved to ``out`` if given.

    Every option is checked before a dataset is read (``InputError``). With ``env_id`` the
    datasets must fit that env's spaces; they may come from other envs (Task 4 learns from the
    sub-tasks' demonstrations too).
    """
    check_psl_options(
        target_accuracy=target_accuracy,
        max_passes=max_passes,
        max_length=max_length,
        criterion=criterion,
        fallback=fallback,
    )
    if env_id is not None:
        env = make_env(env_id)
        try:
            for dataset_id in dataset_ids:
                check_dataset_spaces(
                    load_dataset(dataset_id), env.observation_space, env.action_space, env_id
                )
        finally:
            env.close()
    agent = fit_psl(
        load_demonstrations(dataset_ids),
        encoder=encoder,
        target_accuracy=target_accuracy,
        max_passes=max_passes,
        max_length=max_length,
        criterion=criterion,
        fallback=fallback,
    )
    agent.training["datasets"] = list(dataset_ids)
    if out is not None:
        agent.save(out)
    return agent


def train_bc(
    dataset_ids: Sequence[str], out: str | os.PathLike, *, seed: int = 0, **opts: Any
) -> BaselineAgent:
    """Behaviour cloning on Minari datasets, saved to ``out``; see :mod:`psl_gym.agents.bc`."""
    require_sb3()
    from psl_gym.agents import bc  # torch: only once it is known to be there

    return bc.train_bc(dataset_ids, out, seed=seed, **opts)


def fit_bc(demos: Demonstrations, *, seed: int = 0, **opts: Any) -> BaselineAgent:
    """Behaviour cloning on demonstrations in memory; see :mod:`psl_gym.agents.bc`."""
    require_sb3()
    from psl_gym.agents import bc  # torch: only once it is known to be there

    return bc.fit_bc(demos, seed=seed, **opts)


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
    from psl_gym.agents import ppo  # torch: only once it is known to be there

    return ppo.train_ppo(env_id, out, timesteps=timesteps, seed=seed, env_kwargs=env_kwargs, **opts)
