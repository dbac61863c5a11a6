"""Behaviour cloning: an SB3 policy network fitted to the demonstrated commands.

Written here rather than taken from the ``imitation`` library, whose releases pin gymnasium 0.29
and SB3 2.2 (psl-gym runs gymnasium 1.x and SB3 2.4+); BC itself is a few lines of supervised
learning: maximise the log-likelihood of the demonstrated action (plus a small entropy bonus, as
``imitation``'s BC does) with Adam on minibatches.

The action is a choice among the native speed pairs the demonstrations used (a Discrete action
of ``ActorCriticPolicy``), as PSL's action events are: a teacher at a keyboard sends a few
integer commands, and a Gaussian fitted to them would blur "turn" and "go" into "half turn".
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from psl_gym.agents.baseline import (
    HISTORY_STAGES,
    BaselineAgent,
    StageFeatures,
    demonstration_arrays,
    make_policy_network,
    torch_threads,
)
from psl_gym.data.datasets import Demonstrations, load_demonstrations
from psl_gym.errors import InputError

GRADIENT_STEPS = 4000
BATCH_SIZE = 256
LEARNING_RATE = 1e-3
ENTROPY_WEIGHT = 1e-3  # imitation's BC default


def fit_bc(
    demos: Demonstrations,
    *,
    seed: int = 0,
    history: int = HISTORY_STAGES,
    gradient_steps: int = GRADIENT_STEPS,
    batch_size: int = BATCH_SIZE,
    learning_rate: float = LEARNING_RATE,
) -> BaselineAgent:
    """Fit a BC policy to every episode of ``demos`` and return it.

    ``agent.training`` records the episodes, samples, steps, loss, the accuracy on the
    training stages and the seconds taken.
    """
    for name, value in (("gradient_steps", gradient_steps), ("batch_size", batch_size)):
        if not isinstance(value, int) or value < 1:
            raise InputError(f"{name} must be a whole number >= 1, got {value!r}")
    try:
        features = StageFeatures(history)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    started = time.perf_counter()
    inputs, targets, commands = demonstration_arrays(demos, features)
    rng = np.random.default_rng(seed)
    with torch_threads():
        torch.manual_seed(seed)
        policy = make_policy_network(features, commands)
        optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
        inputs_t, targets_t = torch.as_tensor(inputs), torch.as_tensor(targets)
        policy.set_training_mode(True)
        for _ in range(gradient_steps):
            batch = torch.as_tensor(rng.integers(0, len(inputs), size=batch_size))
            distribution = policy.get_distribution(inputs_t[batch])
            log_likelihood = distribution.log_prob(targets_t[batch]).mean()
            loss = -log_likelihood - ENTROPY_WEIGHT * distribution.entropy().mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        policy.set_training_mode(False)
        with torch.no_grad():
            distribution = policy.get_distribution(inputs_t)
            accuracy = float((distribution.mode() == targets_t).float().mean())
            final_loss = float(-distribution.log_prob(targets_t).mean())
    training = {
        "env_ids": demos.env_ids,
        "episodes": len(demos.episodes),
        "samples": len(inputs),
        "gradient_steps": gradient_steps,
        "batch_size": batch_size,
        "learning_rate": learning_rate,
        "seed": seed,
        "final_loss": final_loss,
        "training_accuracy": accuracy,
        "seconds": time.perf_counter() - started,
    }
    return BaselineAgent(
        "bc",
        policy,
        features=features,
        commands=commands,
        max_speed=demos.max_speed,
        training=training,
    )


def train_bc(
    dataset_ids: Sequence[str], out: str | os.PathLike, *, seed: int = 0, **options: Any
) -> BaselineAgent:
    """:func:`fit_bc` on every episode of the Minari datasets, saved to ``out``."""
    repeated = sorted({d for d in dataset_ids if list(dataset_ids).count(d) > 1})
    if repeated:
        raise InputError(f"dataset {', '.join(map(repr, repeated))} given more than once")
    started = time.perf_counter()
    demos = load_demonstrations(dataset_ids)
    agent = fit_bc(demos, seed=seed, **options)
    agent.training["datasets"] = list(dataset_ids)
    agent.training["seconds"] = time.perf_counter() - started  # dataset reading included
    agent.save(out)
    return agent
