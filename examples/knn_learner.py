"""A learner of your own under psl-gym's benchmark: k nearest neighbours over the last 2 s of IR.

From the repository's root (or with this folder's parent on ``PYTHONPATH``):

    psl-gym benchmark KheperaLoad-v0 --agent examples.knn_learner:train --sets 2 --rollouts 10

``train(demos)`` gets one demonstration set (``psl_gym.data.datasets.Demonstrations``) and
returns a policy with SB3's ``predict``; the benchmark trains it on every set and plays it on
the set's test layouts, as it does every agent (docs/benchmark.md, "Running it": "Your own
learner").

The learner: each demonstrated stage's input is BC's (the last 20 stages of the 8 IR readings
/ 1023, zeros before the episode's start), its label the command the teacher sent. At each
stage the robot sends the command most common among the ``K`` demonstrated stages whose inputs
are nearest (Euclidean; of equally near ones, the earlier demonstrated), a tied vote going to
the nearest. K and the window were set before any run, not tuned.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from psl_gym.agents.baseline import StageFeatures, demonstration_arrays
from psl_gym.envs.khepera import IR_MAX_READING, normalized_action

K = 5  # neighbours that vote


class NearestNeighbours:
    """The demonstrated inputs and commands; SB3's ``predict``, its state the recent readings."""

    def __init__(self, demos: Any, features: StageFeatures | None = None) -> None:
        self.features = features or StageFeatures()
        inputs, self.labels, commands = demonstration_arrays(demos, self.features)
        # Distances in whole reading steps, in float64: exact (every sum stays below 2**53),
        # so equally near stages tie exactly and the earlier one goes first.
        self.inputs = self.steps(inputs)
        self.squared = (self.inputs**2).sum(axis=1)
        self.max_speed = demos.max_speed  # the env is driven at the demonstrations' speed
        self.actions = np.stack([normalized_action(c, self.max_speed) for c in commands])
        self.observation_space, self.action_space = demos.observation_space, demos.action_space

    @staticmethod
    def steps(inputs: np.ndarray) -> np.ndarray:
        """Inputs (readings / 1023) as whole readings again."""
        return np.rint(np.asarray(inputs, np.float64) * IR_MAX_READING)

    def command(self, query: np.ndarray) -> int:
        """The voted command index for one flattened input (readings / 1023)."""
        query = self.steps(query)
        distances = self.squared - 2.0 * (self.inputs @ query) + float(query @ query)
        # the K first by (distance, stage): a stable sort of those no farther than the K-th
        # (one pass over all stages, where a full sort of them cost 3.6x the benchmark's time)
        kth = np.partition(distances, min(K, len(distances)) - 1)[min(K, len(distances)) - 1]
        within = np.flatnonzero(distances <= kth)
        nearest = within[np.argsort(distances[within], kind="stable")][:K]
        votes = np.bincount(self.labels[nearest])
        return int(next(label for label in self.labels[nearest] if votes[label] == votes.max()))

    def predict(
        self,
        observation: Any,
        state: np.ndarray | None = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's ``predict``, batched when ``observation`` is ``(n, 8)``; deterministic."""
        stages, batched = self.features.advance(observation, state, episode_start)
        queries = self.features.flatten(stages)
        actions = self.actions[[self.command(query) for query in queries]]
        return (actions if batched else actions[0]), stages


def train(demos: Any, **options: Any) -> NearestNeighbours:
    """The benchmark's entry point: a learner for one set's demonstrations (no options)."""
    if options:
        raise ValueError(f"the nearest-neighbour learner takes no options, got {sorted(options)}")
    return NearestNeighbours(demos)
