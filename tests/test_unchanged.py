"""Behaviour is unchanged by refactoring: a short run's figures equal those measured before.

The figures were measured on 2026-12-15 with the code before the package was split into layers
(teacher demonstrations, the trained library and its rollouts); the same seeds must give the
same demonstrations, libraries and results. Change them only with a change of behaviour, and
say so in ``docs/experiments.md``. Re-measured on 2026-12-15, because the teacher (it watches
the arena from above, not the IR) and the tasks (140 mm corridors, hands that withdraw within
about a second) changed deliberately, and on 2026-12-20, because the PSL agent's sequences begin
with the episode's start (its libraries and rollouts; the demonstrations are the same).
``python3 tests/test_unchanged.py`` prints today's.
"""

import hashlib

import numpy as np
import pytest

from psl_gym.experiments.evaluation import evaluate_policy_on_env
from psl_gym.experiments.recording import record_dataset
from psl_gym.experiments.training import train_psl

# env id -> (demonstrations' digest, steps, library size, training events, passes,
#            rollout steps, rollout successes, no-match events)
BEFORE = {
    "KheperaLoad-v0": ("9fc58c24dffdedec", 253, 866, 508, 19, [178, 200], [False, False], 294),
    "KheperaUnload-v0": ("855ec453d50c3c4e", 209, 725, 420, 20, [199, 503], [False, False], 592),
}


def measure(env_id: str) -> tuple:
    """The short run's figures, as ``BEFORE`` lists them."""
    dataset = record_dataset(
        env_id, "unchanged-v0", episodes=2, seed=3, progress=False, overwrite=True
    )
    digest = hashlib.sha256()
    for episode in dataset.iterate_episodes():
        digest.update(np.asarray(episode.observations, dtype=np.float32).tobytes())
        digest.update(np.asarray(episode.actions, dtype=np.float32).tobytes())
    agent = train_psl(["unchanged-v0"])
    stats = agent.statistics()
    report = evaluate_policy_on_env(env_id, agent, 2, seed=10_000)
    return (
        digest.hexdigest()[:16],
        int(dataset.total_steps),
        stats["library_size"],
        stats["training_events"],
        stats["passes"],
        [episode["steps"] for episode in report["per_episode"]],
        [episode["success"] for episode in report["per_episode"]],
        report["no_match_events"],
    )


@pytest.mark.parametrize("env_id", sorted(BEFORE))
def test_a_short_run_gives_the_figures_of_before(env_id, datasets_path):
    assert measure(env_id) == BEFORE[env_id]


if __name__ == "__main__":  # python3 tests/test_unchanged.py: the figures of today's code
    import os
    import tempfile

    os.environ["MINARI_DATASETS_PATH"] = tempfile.mkdtemp()
    for env_id in sorted(BEFORE):
        print(f"    {env_id!r}: {measure(env_id)!r},")
