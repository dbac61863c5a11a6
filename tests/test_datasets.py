"""Damaged episodes in a dataset's HDF5 data, and crashes while an episode is being added."""

import json

import gymnasium as gym
import h5py
import minari
import numpy as np
import pytest
from helpers import FAKE_ID, DriveToWall

from psl_gym import fileio
from psl_gym.cli import main
from psl_gym.data.datasets import (
    DatasetWriter,
    dataset_path,
    load_dataset,
    load_demonstrations,
)
from psl_gym.data.episodes import run_episode
from psl_gym.errors import InputError
from psl_gym.experiments.recording import record_dataset


def record(dataset_id, episodes=2, seed=0):
    return record_dataset(
        FAKE_ID, dataset_id, episodes=episodes, seed=seed, agent=DriveToWall(), progress=False
    )


def seeds(dataset):
    return [m["seed"] for m in dataset.storage.get_episode_metadata(range(dataset.total_episodes))]


# ------------------------------------------------------------------ damaged episodes


def drop(group, name):
    del group[name]


def replace(group, name, data):
    del group[name]
    group[name] = data


def set_value(group, name, index, value):
    data = group[name][()]
    data[index] = value
    replace(group, name, data)


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        (lambda g: drop(g, "actions"), "object 'actions' doesn't exist"),
        (lambda g: drop(g, "observations"), "object 'observations' doesn't exist"),
        (lambda g: drop(g, "rewards"), "object 'rewards' doesn't exist"),
        (lambda g: replace(g, "observations", g["observations"][:5]),
         "has 5 observations and .* actions; an episode has one more observation than actions"),
        (lambda g: replace(g, "observations", g["observations"][:, :7]),
         r"its observations have shape \(\d+, 7\), not \(steps, 8\)"),
        (lambda g: replace(g, "actions", g["actions"][:, 0]),
         r"its actions have shape \(\d+,\), not \(steps, 2\)"),
        (lambda g: replace(g, "actions", np.array([b"x"] * len(g["actions"]))),
         "its actions are no array of numbers"),
        (lambda g: replace(g, "rewards", g["rewards"][:3]), "but rewards of shape \\(3,\\)"),
        # values a learner failed on mid-training, with a traceback (a review)
        (lambda g: set_value(g, "actions", (3, 0), np.nan),
         "its actions hold a value that is not finite .* in row 3"),
        (lambda g: set_value(g, "observations", (2, 2), np.inf), "not finite .* in row 2"),
        (lambda g: set_value(g, "observations", (4, 2), -50.0),
         "its observations hold a value outside the dataset's space \\(0 to 1023\\) in row 4"),
        (lambda g: set_value(g, "actions", (1, 1), 1.5),
         "outside the dataset's space \\(-1 to 1\\)"),
    ],
)  # fmt: skip
def test_a_damaged_episode_is_a_clear_error_naming_the_dataset_and_episode(
    datasets_path, capsys, damage, problem
):
    record("damaged-v0")
    data = dataset_path("damaged-v0") / "data" / "main_data.hdf5"
    with h5py.File(data, "a") as file:
        damage(file["episode_1"])
    expected = f"dataset 'damaged-v0' has a damaged episode 1 .*{problem}"
    with pytest.raises(InputError, match=expected):
        load_demonstrations(["damaged-v0"])
    assert main(["train", "damaged-v0", "--out", str(datasets_path / "agent.json")]) == 2
    err = capsys.readouterr().err
    assert "damaged episode 1" in err and "Traceback" not in err
    assert not (datasets_path / "agent.json").exists()


def test_plotting_a_damaged_episode_is_a_clear_error(datasets_path):
    from psl_gym.experiments.evaluation import plot_demonstration_and_repetition

    record("damaged-v0")
    data = dataset_path("damaged-v0") / "data" / "main_data.hdf5"
    with h5py.File(data, "a") as file:
        drop(file["episode_0"], "actions")
    with pytest.raises(InputError, match="dataset 'damaged-v0' has a damaged episode 0"):
        plot_demonstration_and_repetition(
            "damaged-v0", DriveToWall(), datasets_path / "p.png", env_id=FAKE_ID
        )
    assert not (datasets_path / "p.png").exists()


def test_whole_episodes_are_read_as_minari_reads_them(datasets_path):
    record("whole-v0")
    demos = load_demonstrations(["whole-v0"])
    for ours, theirs in zip(demos.episodes, minari.load_dataset("whole-v0"), strict=True):
        np.testing.assert_array_equal(ours.observations, theirs.observations)
        np.testing.assert_array_equal(ours.actions, theirs.actions)


# ------------------------------------------------------------------ crashes while adding


class Crash(BaseException):
    """The process dying (a power cut, SIGKILL, the OOM killer) in the middle of a write."""


def die_halfway_through_the_next_metadata_write(monkeypatch):
    """The next write of a ``metadata.json`` stops after 40 bytes, whether it goes in place
    (Minari's ``json.dump``) or through psl-gym's atomic writer."""
    due = [True]

    def takes(name):
        if str(name).endswith("metadata.json") and due[0]:
            due[0] = False
            return True
        return False

    real_dump = json.dump

    def dump(value, stream, *args, **kwargs):
        if takes(getattr(stream, "name", "")):
            stream.write(json.dumps(value, *args, **kwargs)[:40])
            stream.flush()
            raise Crash
        return real_dump(value, stream, *args, **kwargs)

    real_write = fileio.write_bytes_atomic

    def write(path, data):
        if takes(path):
            with fileio.atomic_output(path) as stream:
                stream.write(data[:40])
                stream.flush()
                raise Crash
        return real_write(path, data)

    monkeypatch.setattr(json, "dump", dump)
    monkeypatch.setattr(fileio, "write_bytes_atomic", write)


@pytest.mark.parametrize("append", [False, True])
def test_a_crash_while_an_episode_is_added_leaves_the_dataset_readable(
    datasets_path, monkeypatch, append
):
    env = gym.make(FAKE_ID)
    if append:
        record("crash-v0", episodes=1)
    with (
        pytest.raises(Crash),
        monkeypatch.context() as patch,
        DatasetWriter("crash-v0", env, append=append) as writer,
    ):
        if not append:
            writer.add(run_episode(env, DriveToWall(), seed=0))  # published with it
        die_halfway_through_the_next_metadata_write(patch)
        writer.add(run_episode(env, DriveToWall(), seed=1))
    for dataset in (load_dataset("crash-v0"), minari.load_dataset("crash-v0")):
        assert dataset.total_episodes == 1 and seeds(dataset) == [0]
    assert len(load_demonstrations(["crash-v0"]).episodes) == 1

    # appending later takes up after the last saved episode, not after the one that died
    with DatasetWriter("crash-v0", env, append=True) as writer:
        writer.add(run_episode(env, DriveToWall(), seed=2))
    dataset = minari.load_dataset("crash-v0")
    assert seeds(dataset) == [0, 2]
    assert dataset.total_steps == sum(len(episode) for episode in dataset)
