"""The example learner of your own (``examples/knn_learner.py``): its vote, its ``predict`` and
its place in the benchmark."""

import numpy as np
import pytest

from examples import knn_learner
from psl_gym.experiments import benchmark as bench
from psl_gym.experiments import protocol


def voter(inputs, labels):
    """A learner over hand-made one-number inputs (no demonstrations needed for the vote)."""
    learner = knn_learner.NearestNeighbours.__new__(knn_learner.NearestNeighbours)
    learner.inputs = knn_learner.NearestNeighbours.steps(np.reshape(inputs, (-1, 1)))
    learner.squared = (learner.inputs**2).sum(axis=1)
    learner.labels = np.asarray(labels)
    return learner


def test_the_most_common_command_of_the_five_nearest_wins():
    learner = voter([0.0, 0.1, 0.2, 0.3, 0.4, 9.0], [0, 0, 1, 1, 1, 0])
    assert learner.command(np.array([0.0], np.float32)) == 1  # 3 of 5, the far 0 not counted


def test_of_equally_near_stages_the_earlier_demonstrated_votes():
    learner = voter([0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], [0, 1, 1, 2, 2, 2, 2])
    assert learner.command(np.array([1.0], np.float32)) == 2  # stages 1-4 vote: 1, 1, 2, 2


def test_its_neighbours_are_the_first_k_of_a_stable_sort():
    rng = np.random.default_rng(0)
    for size in (1, 3, 5, 40):
        inputs = rng.integers(0, 4, size).astype(np.float32)  # many equal distances
        labels = rng.integers(0, 3, size)
        learner = voter(inputs, labels)
        for query in (0.0, 1.0, 2.0, 3.0):  # whole readings: exact ties
            distances = (inputs - query) ** 2
            nearest = np.argsort(distances, kind="stable")[: knn_learner.K]
            votes = np.bincount(labels[nearest])
            expected = next(lb for lb in labels[nearest] if votes[lb] == votes.max())
            assert learner.command(np.array([query], np.float32)) == expected


def test_a_tied_vote_goes_to_the_nearest():
    learner = voter([0.0, 0.1, 0.2, 0.3, 0.4], [2, 0, 1, 0, 1])
    assert learner.command(np.array([0.05], np.float32)) == 0  # 0 and 1 tie; 0 is nearer
    assert learner.command(np.array([0.4], np.float32)) == 1


@pytest.fixture(scope="module")
def demos():
    return bench.demonstrations([(protocol.LOAD, (500_000, 500_001))])


def test_it_sends_demonstrated_commands_and_batches_as_it_acts_alone(demos):
    policy = knn_learner.train(demos)
    observations = np.asarray(demos.episodes[0].observations[:30], np.float32)
    alone, state = [], None
    for index, observation in enumerate(observations):
        action, state = policy.predict(observation, state, episode_start=np.array([index == 0]))
        alone.append(action)
    pair = np.stack([observations, observations[::-1]], axis=1)  # two envs, (30, 2, 8)
    together, together_both, state = [], [], None
    for index, observations_now in enumerate(pair):
        actions, state = policy.predict(observations_now, state, np.array([index == 0] * 2))
        together.append(actions[0])
        together_both.append(actions)
    assert np.array_equal(np.stack(alone), np.stack(together))
    reversed_alone, state = [], None  # env 1 alone: the same as in the pair
    for index, observation in enumerate(observations[::-1]):
        action, state = policy.predict(observation, state, episode_start=np.array([index == 0]))
        reversed_alone.append(action)
    assert np.array_equal(np.stack(reversed_alone), np.stack([a[1] for a in together_both]))
    demonstrated = {tuple(a) for episode in demos.episodes for a in np.asarray(episode.actions)}
    assert {tuple(a) for a in np.stack(alone)} <= demonstrated


def test_an_episode_start_in_the_middle_forgets_the_readings_before(demos):
    policy = knn_learner.train(demos)
    observations = np.asarray(demos.episodes[0].observations[:40], np.float32)
    state = None
    for observation in observations[:25]:  # another episode's readings first
        _, state = policy.predict(observation, state)
    restarted = []
    for index, observation in enumerate(observations[25:]):
        action, state = policy.predict(observation, state, episode_start=np.array([index == 0]))
        restarted.append(action)
    fresh, state = [], None
    for observation in observations[25:]:
        action, state = policy.predict(observation, state)
        fresh.append(action)
    assert np.array_equal(np.stack(restarted), np.stack(fresh))


def test_a_nan_reading_is_a_clear_error(demos):
    with pytest.raises(ValueError, match="finite"):
        knn_learner.train(demos).predict(np.full(8, np.nan, np.float32))


def test_it_runs_under_the_benchmark_as_any_agent():
    summary, _ = bench.benchmark(
        [protocol.LOAD], ["examples.knn_learner:train"], sets=1, rollouts=1, workers=1
    )
    (row,) = summary["results"]
    assert row["agent"] == "examples.knn_learner:train" and row["rollouts"] == 1


def test_it_is_an_agent_of_the_benchmark_and_takes_no_options(demos):
    (job,) = bench.plan([protocol.LOAD], ["examples.knn_learner:train"], sets=1, rollouts=1)
    assert dict(job.demonstration_seeds)[protocol.LOAD]
    with pytest.raises(ValueError, match="no options"):
        knn_learner.train(demos, k=3)
