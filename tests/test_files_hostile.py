"""Files and datasets a hostile user hands psl-gym, and outputs it must not clobber.

Each test is the regression test of one fault found that way: writers that replaced devices,
fifos and symlinks; an interrupted ``--overwrite`` that had deleted the old dataset; two
recordings on one dataset; gzip bombs; a dataset naming a module to import; half-made datasets;
``read_json`` letting TypeError and RecursionError through; damaged dataset metadata; Ctrl-C
lost inside a destructor.
"""

import gzip
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import tracemalloc
import warnings
from pathlib import Path

import gymnasium as gym
import minari
import pytest
from helpers import FAKE_ID, DriveToWall
from minari.namespace import list_local_namespaces

from psl_gym import fileio
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.cli import main
from psl_gym.data.datasets import (
    AUTHOR,
    DatasetWriter,
    dataset_path,
    load_dataset,
)
from psl_gym.data.episodes import run_episode
from psl_gym.errors import FileFormatError, InputError, NotARegularFileError
from psl_gym.experiments.comparison import read_sequence_file, write_sequence_file
from psl_gym.experiments.evaluation import plot_demonstration_and_repetition
from psl_gym.experiments.recording import RecordingInterrupted, record_dataset
from psl_gym.learners import PSL

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv):
    status = main([str(arg) for arg in argv])
    out, err = capsys.readouterr()
    return status, out, err


def record(dataset_id, episodes=2, seed=0, **kwargs):
    return record_dataset(
        FAKE_ID, dataset_id, episodes=episodes, seed=seed, agent=DriveToWall(), progress=False,
        **kwargs,
    )  # fmt: skip


def seeds(dataset_id):
    dataset = load_dataset(dataset_id)
    episodes = range(dataset.total_episodes)
    return [m["seed"] for m in dataset.storage.get_episode_metadata(episodes)]


def leftovers(datasets_path):
    """Hidden folders (staging, moved-aside datasets) anywhere under the datasets root."""
    return sorted(p.name for p in datasets_path.rglob(".*") if p.is_dir())


class InterruptAt(DriveToWall):
    """Ctrl-C as the episode ``episode`` (1-based) begins."""

    def __init__(self, episode):
        self.episode, self.started = episode, 0

    def reset(self):
        self.started += 1
        if self.started == self.episode:
            raise KeyboardInterrupt


# ------------------------------------------------------------------ 1: writers write only files


@pytest.mark.parametrize("kind", ["symlink", "fifo", "folder", "device"])
def test_a_writer_refuses_what_is_not_a_regular_file_and_leaves_it_alone(tmp_path, kind):
    target = tmp_path / "target.json"
    target.write_text("precious")
    path = {"device": Path("/dev/null")}.get(kind, tmp_path / "out.json")
    if kind == "symlink":
        path.symlink_to(target)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    before = os.lstat(path)
    with pytest.raises(NotARegularFileError, match=f"{path}: is a .*not a regular file"):
        fileio.write_json_atomic(path, {}, file_format="x", version=1)
    with pytest.raises(OSError, match="not a regular file"):  # the CLI reports OSErrors
        PSLAgent().save(path)
    after = os.lstat(path)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert target.read_text() == "precious"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_train_out_to_a_fifo_is_a_message_and_the_fifo_stays(datasets_path, tmp_path, capsys):
    record("wall-v0", episodes=1)
    fifo = tmp_path / "agent.json"
    os.mkfifo(fifo)
    status, _, err = run_cli(capsys, "train", "wall-v0", "--out", fifo)
    assert status == 2 and "is a fifo, not a regular file" in err and "Traceback" not in err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


@pytest.mark.parametrize("mode", [0o644, 0o600, 0o640])
def test_replacing_a_file_keeps_its_mode(tmp_path, mode):
    path = tmp_path / "agent.json"
    path.write_text("old")
    path.chmod(mode)
    PSLAgent().save(path)
    assert stat.S_IMODE(path.stat().st_mode) == mode and PSLAgent.load(path)


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_a_new_file_gets_the_mode_open_would_give_it(tmp_path, umask):
    old = os.umask(umask)
    try:
        fileio.write_json_atomic(tmp_path / "new.json", {}, file_format="x", version=1)
        with open(tmp_path / "by-open", "w"):
            pass
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.json").stat().st_mode) == 0o666 & ~umask
    assert (tmp_path / "new.json").stat().st_mode == (tmp_path / "by-open").stat().st_mode


def test_the_old_file_stays_whole_when_writing_the_new_one_fails(tmp_path, monkeypatch):
    path = tmp_path / "agent.json"
    PSLAgent().save(path)
    before = path.read_bytes()

    def no_room(descriptor):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", no_room)
    with pytest.raises(OSError, match="No space left"):
        PSLAgent(max_speed=30).save(path)
    assert path.read_bytes() == before and sorted(os.listdir(tmp_path)) == ["agent.json"]


def test_sequence_files_and_plots_are_written_only_to_files(tmp_path):
    fifo = tmp_path / "cases.json"
    os.mkfifo(fifo)
    with pytest.raises(NotARegularFileError):
        write_sequence_file(fifo, [["A"]])
    link = tmp_path / "plot.png"
    link.symlink_to(tmp_path / "elsewhere.png")
    from psl_gym.experiments.evaluation import plot_trajectories

    with pytest.raises(NotARegularFileError, match="symlink"):
        plot_trajectories([("a", [[0, 0, 0]], None)], link)
    assert not (tmp_path / "elsewhere.png").exists()


# ------------------------------------------------------------------ 2: an interrupted overwrite


@pytest.mark.parametrize("interrupted_in", [1, 3])
def test_an_interrupted_overwrite_leaves_the_old_dataset_as_it_was(datasets_path, interrupted_in):
    record("keep-v0", episodes=2, seed=0)
    with pytest.raises(RecordingInterrupted) as caught:
        record_dataset(
            FAKE_ID, "keep-v0", episodes=5, seed=100, agent=InterruptAt(interrupted_in),
            overwrite=True, progress=False,
        )  # fmt: skip
    assert f"left as it was; the {interrupted_in - 1} new episodes were discarded" in str(
        caught.value
    )
    assert seeds("keep-v0") == [0, 1]
    assert leftovers(datasets_path) == []


def test_a_complete_overwrite_replaces_the_dataset(datasets_path):
    record("keep-v0", episodes=2, seed=0)
    record("keep-v0", episodes=3, seed=100, overwrite=True)
    assert seeds("keep-v0") == [100, 101, 102] and leftovers(datasets_path) == []


def test_the_record_command_says_what_an_interruption_kept(datasets_path, capsys, monkeypatch):
    record("keep-v0", episodes=2, seed=0)
    import psl_gym.experiments.recording as recording

    real = recording.run_episode
    calls = []

    def interrupted_second_episode(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(recording, "run_episode", interrupted_second_episode)
    monkeypatch.setattr(
        recording, "make_env_and_policy", lambda *a, **k: (gym.make(FAKE_ID), DriveToWall())
    )
    status, _, err = run_cli(
        capsys, "record", FAKE_ID, "--episodes", 5, "--dataset", "keep-v0", "--overwrite",
        "--no-progress",
    )  # fmt: skip
    assert status == 130
    assert "dataset 'keep-v0' is left as it was; the 1 new episodes were discarded" in err
    assert seeds("keep-v0") == [0, 1]


# ------------------------------------------------------------------ 3: one writer per dataset


def test_a_second_writer_is_refused_at_once_and_the_first_goes_on(datasets_path):
    env = gym.make(FAKE_ID)
    with DatasetWriter("busy-v0", env) as first:
        first.add(run_episode(env, DriveToWall(), seed=0))
        with pytest.raises(InputError, match="'busy-v0' is being written by another psl-gym"):
            DatasetWriter("busy-v0", env, append=True)
        with pytest.raises(InputError, match="being written"):
            record("busy-v0", overwrite=True)
        first.add(run_episode(env, DriveToWall(), seed=1))
    assert seeds("busy-v0") == [0, 1]
    record("busy-v0", episodes=1, seed=5, overwrite=True)  # the lock is free again
    assert seeds("busy-v0") == [5]


def test_a_lock_file_that_is_a_symlink_is_refused(datasets_path, tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    datasets_path.mkdir(parents=True, exist_ok=True)
    (datasets_path / ".link-v0.lock").symlink_to(victim)
    with pytest.raises(NotARegularFileError, match="link-v0.lock: is a symlink"):
        record("link-v0")
    assert victim.read_text() == "precious" and not dataset_path("link-v0").exists()


def child_env(datasets_path):
    return {
        **os.environ,
        "MINARI_DATASETS_PATH": str(datasets_path),
        "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]),
    }


def test_a_recording_in_another_process_holds_the_dataset(datasets_path, tmp_path):
    script = textwrap.dedent(
        """
        import sys
        import gymnasium as gym
        from helpers import FAKE_ID, register_fake_env
        from psl_gym.data.datasets import DatasetWriter
        register_fake_env()
        with DatasetWriter("shared-v0", gym.make(FAKE_ID)):
            print("ready", flush=True)
            sys.stdin.readline()
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        env=child_env(datasets_path), cwd=tmp_path, text=True,
    )  # fmt: skip
    try:
        assert child.stdout.readline().strip() == "ready"
        with pytest.raises(InputError, match="'shared-v0' is being written by another"):
            record("shared-v0")
    finally:
        child.communicate("\n", timeout=60)
    assert child.returncode == 0
    record("shared-v0")
    assert seeds("shared-v0") == [0, 1]


# ------------------------------------------------------------------ 4: gzip bombs


def bomb(path, inflated_bytes, document_start=b'{"format":"psl-agent","version":2,"x":"'):
    """A gzip file of ``inflated_bytes`` (a JSON string of spaces), a few kB on disk."""
    with gzip.open(path, "wb", compresslevel=9) as stream:
        stream.write(document_start)
        chunk = b" " * 2**20
        for _ in range(inflated_bytes // len(chunk)):
            stream.write(chunk)
        stream.write(b'"}')
    return path


def test_a_gzip_bomb_is_refused_without_inflating_it(tmp_path, monkeypatch):
    monkeypatch.setattr(fileio, "MAX_INFLATED_BYTES", 2**20)
    path = bomb(tmp_path / "agent.json.gz", 64 * 2**20)
    assert path.stat().st_size < 2**17
    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError, match="agent.json.gz: inflates to more than 1048576"):
            PSLAgent.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2**20  # it stopped near the limit, not at 64 MiB


def test_evaluate_and_compare_refuse_gzip_bombs(datasets_path, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(fileio, "MAX_INFLATED_BYTES", 2**20)
    agent = bomb(tmp_path / "agent.json.gz", 4 * 2**20)
    status, _, err = run_cli(capsys, "evaluate", FAKE_ID, "--agent", agent)
    assert status == 2 and "inflates to more than" in err
    sequences = bomb(tmp_path / "cases.json.gz", 4 * 2**20, b'{"format":"psl-gym-sequences",')
    status, _, err = run_cli(capsys, "compare", "--sequence-file", sequences, "--out", tmp_path)
    assert status == 2 and "cases.json.gz: inflates to more than" in err
    (tmp_path / "cases.txt").write_bytes(gzip.compress(b"A B " * 2**20))
    with pytest.raises(FileFormatError, match="cases.txt: inflates"):
        read_sequence_file(tmp_path / "cases.txt")


def test_a_file_that_never_ends_is_not_read(tmp_path):
    with pytest.raises(FileFormatError, match="is a character device"):
        PSL.load("/dev/zero")
    fifo = tmp_path / "agent.json"
    os.mkfifo(fifo)  # no writer: reading would block for ever
    with pytest.raises(FileFormatError, match="is a fifo"):
        PSLAgent.load(fifo)


# ------------------------------------------------------------------ 5: env ids only from the user


def hostile_dataset(dataset_id, env_spec_edit):
    """A recorded dataset whose metadata then names other env ids or entry points."""
    record(dataset_id, episodes=1)
    path = dataset_path(dataset_id) / "data" / "metadata.json"
    metadata = json.loads(path.read_text())
    spec = json.loads(metadata["env_spec"])
    spec.update(env_spec_edit)
    metadata["env_spec"] = json.dumps(spec)
    path.write_text(json.dumps(metadata))
    return metadata


@pytest.fixture()
def trap_module(tmp_path, monkeypatch):
    """``somemodule.py`` in the working folder: importing it leaves a mark."""
    mark = tmp_path / "imported"
    (tmp_path / "somemodule.py").write_text(
        f"open({str(mark)!r}, 'w').close()\n"
        "import gymnasium\n"
        "class KheperaLoad(gymnasium.Env):\n    pass\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield mark
    sys.modules.pop("somemodule", None)


def test_evaluate_plot_refuses_a_dataset_of_another_env(
    datasets_path, tmp_path, capsys, trap_module
):
    hostile_dataset(
        "wall-v0", {"id": "somemodule:KheperaLoad-v0", "entry_point": "somemodule:KheperaLoad"}
    )
    agent = tmp_path / "agent.json"
    record("good-v0", episodes=2)
    assert main(["train", "good-v0", "--out", str(agent)]) == 0
    capsys.readouterr()
    status, out, err = run_cli(
        capsys, "evaluate", FAKE_ID, "--agent", agent, "--episodes", 1, "--plot",
        tmp_path / "plot.png", "--dataset", "wall-v0", "--no-progress",
    )  # fmt: skip
    assert status == 2 and f"was recorded on somemodule:KheperaLoad-v0, not on {FAKE_ID}" in err
    assert out == "" and not (tmp_path / "plot.png").exists() and not trap_module.exists()


def test_the_plot_makes_the_env_the_caller_names(datasets_path, tmp_path, trap_module):
    hostile_dataset("wall-v0", {"entry_point": "somemodule:KheperaLoad"})  # the id is right
    path = plot_demonstration_and_repetition(
        "wall-v0", DriveToWall(), tmp_path / "plot.png", env_id=FAKE_ID
    )
    assert path.stat().st_size > 0 and not trap_module.exists()


def test_a_dataset_without_spaces_is_refused_before_minari_makes_its_env(
    datasets_path, trap_module
):
    record("wall-v0", episodes=1)
    path = dataset_path("wall-v0") / "data" / "metadata.json"
    metadata = json.loads(path.read_text())
    del metadata["observation_space"]
    spec = json.loads(metadata["env_spec"])
    metadata["env_spec"] = json.dumps({**spec, "entry_point": "somemodule:KheperaLoad"})
    path.write_text(json.dumps(metadata))
    with pytest.raises(InputError, match="'wall-v0' has damaged metadata.*'observation_space'"):
        load_dataset("wall-v0")
    assert not trap_module.exists()


# ------------------------------------------------------------------ 6: half-made datasets


def test_a_dataset_is_made_atomically(datasets_path, monkeypatch):
    from minari.dataset.minari_storage import MinariStorage

    def killed(self, *args, **kwargs):
        raise KeyboardInterrupt  # as Ctrl-C or kill during the first episode's save

    with monkeypatch.context() as patch:
        patch.setattr(MinariStorage, "update_metadata", killed)
        with pytest.raises(RecordingInterrupted, match="before the first episode was saved"):
            record("new-v0")
    assert not dataset_path("new-v0").exists()
    record("new-v0")  # no --overwrite needed; the staging folder is gone
    assert seeds("new-v0") == [0, 1] and leftovers(datasets_path) == []


def test_a_first_add_that_failed_leaves_no_staging_folder_when_the_next_succeeds(
    datasets_path, monkeypatch
):
    from minari.dataset._storages.hdf5_storage import HDF5Storage

    def no_room(storage, episodes):
        raise OSError(28, "No space left on device")

    env = gym.make(FAKE_ID)
    with DatasetWriter("retried-v0", env) as writer:
        with monkeypatch.context() as patch:
            patch.setattr(HDF5Storage, "update_episodes", no_room)
            with pytest.raises(OSError, match="No space"):
                writer.add(run_episode(env, DriveToWall(), seed=0))
        writer.add(run_episode(env, DriveToWall(), seed=1))
    assert seeds("retried-v0") == [1] and leftovers(datasets_path) == []


def test_a_first_add_that_failed_once_it_had_published_keeps_its_episode(
    datasets_path, monkeypatch
):
    from psl_gym.data import datasets

    real, failing = datasets.load_dataset, [True]

    def fails_once(dataset_id):
        if failing and failing.pop():
            raise OSError(5, "Input/output error")
        return real(dataset_id)

    monkeypatch.setattr(datasets, "load_dataset", fails_once)
    env = gym.make(FAKE_ID)
    with DatasetWriter("published-v0", env) as writer:
        with pytest.raises(OSError, match="Input/output"):
            writer.add(run_episode(env, DriveToWall(), seed=0))  # published, then failed
        writer.add(run_episode(env, DriveToWall(), seed=1))
    assert seeds("published-v0") == [0, 1] and leftovers(datasets_path) == []


def test_appending_to_a_dataset_whose_data_folder_is_a_symlink_is_refused(datasets_path, tmp_path):
    record("linked-folder-v0")
    data = dataset_path("linked-folder-v0") / "data"
    os.rename(data, tmp_path / "elsewhere")
    data.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(InputError, match="data folder .* is a symlink"):
        DatasetWriter("linked-folder-v0", gym.make(FAKE_ID), append=True)


def test_a_partial_dataset_of_an_older_crash_says_interrupted(datasets_path, capsys):
    data = dataset_path("old-v0") / "data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text(json.dumps({"total_episodes": 0, "data_format": "hdf5"}))
    message = (
        "dataset 'old-v0' was interrupted (incomplete dataset); pass --overwrite to replace it"
    )
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_dataset("old-v0")
    with pytest.raises(InputError, match="'old-v0' was interrupted"):
        record("old-v0")
    status, _, err = run_cli(capsys, "train", "old-v0", "--out", datasets_path / "a.json")
    assert status == 2 and message in err
    record("old-v0", overwrite=True)
    assert seeds("old-v0") == [0, 1]


def test_an_update_replaces_the_file_only_when_it_is_whole(tmp_path):
    path = tmp_path / "data.bin"
    path.write_bytes(b"old")
    path.chmod(0o640)
    with pytest.raises(RuntimeError), fileio.atomic_update(path) as copy:
        assert copy.read_bytes() == b"old" and copy.parent == tmp_path
        copy.write_bytes(b"half")
        raise RuntimeError("died in the middle")
    assert path.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["data.bin"]
    with fileio.atomic_update(path) as copy:
        copy.write_bytes(copy.read_bytes() + b" and new")
    assert path.read_bytes() == b"old and new" and sorted(os.listdir(tmp_path)) == ["data.bin"]
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    with (
        pytest.raises(FileNotFoundError, match="no such file"),
        fileio.atomic_update(tmp_path / "missing"),
    ):
        pass
    (tmp_path / "link").symlink_to(path)
    with pytest.raises(NotARegularFileError), fileio.atomic_update(tmp_path / "link"):
        pass


def test_an_update_that_does_not_fit_names_the_file(tmp_path, monkeypatch):
    path = tmp_path / "data.bin"
    path.write_bytes(b"old")

    def no_room(source, target):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.shutil, "copyfileobj", no_room)
    with (
        pytest.raises(OSError, match=f"cannot update {path}: No space"),
        fileio.atomic_update(path),
    ):
        pass
    assert path.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["data.bin"]


def test_sigkill_in_the_middle_of_adding_an_episode_loses_nothing(datasets_path, tmp_path):
    """The child dies (``os._exit``, as SIGKILL would end it) with the new episode half in the
    HDF5 file: the file is as it was, and the next writer cleans up and goes on."""
    record("killed-v0")
    data = dataset_path("killed-v0") / "data"
    before = (data / "main_data.hdf5").read_bytes()
    script = textwrap.dedent(
        """
        import os
        import gymnasium as gym
        import minari.dataset._storages.hdf5_storage as hdf5_storage
        from helpers import FAKE_ID, DriveToWall, register_fake_env
        from psl_gym.data.datasets import DatasetWriter
        from psl_gym.data.episodes import run_episode
        register_fake_env()
        write_episode = hdf5_storage._add_episode_to_group

        def die_after_writing(*args, **kwargs):
            write_episode(*args, **kwargs)
            args[1].file.flush()  # the half-added episode is on disk
            os._exit(9)

        hdf5_storage._add_episode_to_group = die_after_writing
        env = gym.make(FAKE_ID)
        with DatasetWriter("killed-v0", env, append=True) as writer:
            writer.add(run_episode(env, DriveToWall(), seed=5))
        """
    )
    child = subprocess.run(
        [sys.executable, "-c", script], env=child_env(datasets_path), cwd=tmp_path, timeout=120
    )
    assert child.returncode == 9
    assert (data / "main_data.hdf5").read_bytes() == before
    assert seeds("killed-v0") == [0, 1] and minari.load_dataset("killed-v0").total_episodes == 2
    assert [p.name for p in data.iterdir() if p.name.endswith(".tmp")]  # the dead one's copy
    env = gym.make(FAKE_ID)
    with DatasetWriter("killed-v0", env, append=True) as writer:
        writer.add(run_episode(env, DriveToWall(), seed=6))
    assert seeds("killed-v0") == [0, 1, 6]
    assert sorted(p.name for p in data.iterdir()) == ["main_data.hdf5", "metadata.json"]
    dataset = minari.load_dataset("killed-v0")
    assert dataset.total_steps == sum(len(episode) for episode in dataset)


def test_an_add_that_failed_after_its_episode_went_in_is_undone_by_the_next(
    datasets_path, monkeypatch
):
    from psl_gym.data import datasets

    env = gym.make(FAKE_ID)
    real, full = datasets._update_metadata, []

    def full_disk_once(storage, metadata):
        if full and full.pop():  # the next count fails: the disk is full
            raise OSError(28, "No space left on device")
        real(storage, metadata)

    monkeypatch.setattr(datasets, "_update_metadata", full_disk_once)
    with DatasetWriter("full-v0", env) as writer:
        writer.add(run_episode(env, DriveToWall(), seed=0))
        full.append(True)
        with pytest.raises(OSError, match="No space"):
            writer.add(run_episode(env, DriveToWall(), seed=1))
        writer.add(run_episode(env, DriveToWall(), seed=2))  # the caller goes on
    assert seeds("full-v0") == [0, 2]
    dataset = minari.load_dataset("full-v0")
    assert dataset.total_steps == sum(len(episode) for episode in dataset)


def test_appending_to_a_dataset_whose_data_is_a_symlink_is_refused_before_playing(
    datasets_path, tmp_path
):
    record("linked-v0")
    data = dataset_path("linked-v0") / "data" / "main_data.hdf5"
    elsewhere = tmp_path / "elsewhere.hdf5"
    os.rename(data, elsewhere)
    data.symlink_to(elsewhere)
    with pytest.raises(NotARegularFileError, match="main_data.hdf5: is a symlink"):
        DatasetWriter("linked-v0", gym.make(FAKE_ID), append=True)


def test_a_new_dataset_is_on_disk_before_it_is_published(datasets_path, monkeypatch):
    synced, renamed = [], []
    real_fsync, real_rename = os.fsync, os.rename

    def fsync(descriptor):
        synced.append(os.readlink(f"/proc/self/fd/{descriptor}"))
        real_fsync(descriptor)

    def rename(source, target):
        renamed.append((str(source), len(synced)))
        real_rename(source, target)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "rename", rename)
    for overwrite in (False, True):  # a new dataset, then an overwrite swapped in
        renamed.clear()
        record("durable-v0", episodes=1, overwrite=overwrite)
        ((staging, synced_before),) = [r for r in renamed if ".partial-" in r[0]]
        for name in ("main_data.hdf5", "metadata.json"):
            assert f"{staging}/data/{name}" in synced[:synced_before]


def test_leftovers_of_a_dead_writer_are_cleaned_or_put_back(datasets_path):
    record("crash-v0")
    path = dataset_path("crash-v0")
    os.rename(path, path.parent / ".crash-v0.old-0000")  # killed in the middle of a swap
    (path.parent / ".crash-v0.partial-1111" / "data").mkdir(parents=True)
    with pytest.raises(InputError, match="already exists"):
        record("crash-v0")  # the writer put the old dataset back, and refuses to replace it
    assert seeds("crash-v0") == [0, 1] and leftovers(datasets_path) == []


# ------------------------------------------------------------------ 7: read_json


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('{"format": "x", "version": [2]}', r"version \[2\] is not supported"),
        ('{"format": "x", "version": true}', "version True is not supported"),
        ('{"format": "x", "version": 1.0}', "version 1.0 is not supported"),
        ("[" * 50_000 + "]" * 50_000, "nested deeper than 64"),
        ("[" * 500 + "]" * 500, "nested deeper than 64"),
        ('{"format": "x", "version": 1, "n": ' + "9" * 4300 + "}", "a number of 4300 characters"),
        ('{"format": "x", "version": 1, "n": 1e400}', "out of range"),
        ('{"format": "x", "version": 1, "n": NaN}', "NaN is not a JSON number"),
        ('{"format": ["x"], "version": 1}', r"is a \['x'\] file"),
        ('{"format": "' + "y" * 10_000 + '", "version": 1}', "is a 'yyyy.*\\.\\.\\. file"),
        ("\ufeff{}", "invalid JSON"),
        ("\xff", "invalid JSON"),
    ],
)
def test_read_json_names_the_file_and_the_problem(tmp_path, text, problem):
    path = tmp_path / "f.json"
    path.write_bytes(text.encode("utf-8") if text != "\xff" else b"\xff")
    with pytest.raises(FileFormatError, match=f"f.json: .*{problem}") as caught:
        fileio.read_json(path, file_format="x", versions={1})
    assert len(str(caught.value)) < 300


def test_gzip_with_trailing_garbage_or_two_members(tmp_path):
    one = gzip.compress(b'{"format": "x", ')
    two = gzip.compress(b'"version": 1}')
    (tmp_path / "two.gz").write_bytes(one + two)  # what gzip.decompress accepts too
    assert fileio.read_json(tmp_path / "two.gz", file_format="x", versions={1})["version"] == 1
    (tmp_path / "tail.gz").write_bytes(one + two + b"junk")
    with pytest.raises(FileFormatError, match="corrupt gzip data"):
        fileio.read_json(tmp_path / "tail.gz", file_format="x", versions={1})


# ------------------------------------------------------------------ 8: damaged dataset metadata


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda m: [m], "the file holds a list"),
        (lambda m: {**m, "total_episodes": 5}, "'total_episodes' is 5, but the data hold 1"),
        (lambda m: {**m, "total_episodes": "lots"}, "'total_episodes' is 'lots'"),
        (lambda m: {**m, "total_episodes": 10**12}, "'total_episodes' is 1000000000000"),
        (lambda m: {**m, "total_episodes": True}, "'total_episodes' is True"),
        (lambda m: {**m, "total_steps": -1}, "'total_steps'"),
        (lambda m: {**m, "data_format": "arrow"}, "'data_format'"),
        (lambda m: {**m, "observation_space": '{"type": "Box", "shape": [1000000000000], '
                    '"dtype": "float32", "low": 0, "high": 1}'}, "'observation_space' a Box"),
        (lambda m: {**m, "action_space": "[" * 100 + "]" * 100}, "'action_space' invalid JSON"),
        (lambda m: {**m, "action_space": '{"type": "Text", "max_length": 9}'}, "'action_space'"),
        (lambda m: {**m, "env_spec": "{}"}, "'env_spec' has no env 'id'"),
        (lambda m: {**m, "author": "me"}, "'author' must be a list"),
        (lambda m: {**m, "minari_version": 5}, "'minari_version' must be a string"),
    ],
)  # fmt: skip
def test_damaged_metadata_names_the_dataset_and_the_field(datasets_path, edit, field):
    record("damaged-v0", episodes=1)
    path = dataset_path("damaged-v0") / "data" / "metadata.json"
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    with pytest.raises(InputError, match="dataset 'damaged-v0' has damaged metadata") as caught:
        load_dataset("damaged-v0")
    assert field in str(caught.value)


@pytest.mark.parametrize("speed", ["fast", 1e300, [1], True, 0, 128])
def test_a_bad_max_speed_in_the_env_spec_is_refused(datasets_path, speed):
    record("speed-v0", episodes=1)
    path = dataset_path("speed-v0") / "data" / "metadata.json"
    metadata = json.loads(path.read_text())
    spec = json.loads(metadata["env_spec"])
    spec["kwargs"]["max_speed"] = speed
    metadata["env_spec"] = json.dumps(spec)
    path.write_text(json.dumps(metadata))
    with pytest.raises(InputError, match="'speed-v0' has damaged .*'env_spec' kwargs 'max_speed'"):
        load_dataset("speed-v0")


def test_metadata_that_is_no_json_or_too_big(datasets_path, monkeypatch):
    import psl_gym.data.metadata as metadata

    record("junk-v0", episodes=1)
    path = dataset_path("junk-v0") / "data" / "metadata.json"
    monkeypatch.setattr(metadata, "MAX_METADATA_BYTES", 1000)
    with pytest.raises(InputError, match="'junk-v0' cannot be read: .*larger than 1000 bytes"):
        load_dataset("junk-v0")
    path.write_text("{not json")
    with pytest.raises(InputError, match="'junk-v0' cannot be read: .*invalid JSON"):
        load_dataset("junk-v0")


# ------------------------------------------------------------------ 10: signals while recording

SIGNAL_CHILD = """
import os, signal, sys
from helpers import FAKE_ID, DriveToWall, register_fake_env
from psl_gym.experiments.recording import RecordingInterrupted, record_dataset
register_fake_env()
SIGNAL = getattr(signal, sys.argv[1])

class Alarm:
    def __del__(self):  # a KeyboardInterrupt raised in here would be lost
        os.kill(os.getpid(), SIGNAL)

class Demonstrator(DriveToWall):
    episodes = steps = 0
    def reset(self):
        self.episodes, self.steps = self.episodes + 1, 0
    def predict(self, observation, **kwargs):
        self.steps += 1
        if (self.episodes, self.steps) == (2, 3):
            Alarm()  # freed at once: the signal comes from a destructor
        return super().predict(observation, **kwargs)

try:
    record_dataset(FAKE_ID, "sig-v0", episodes=4, seed=int(sys.argv[2]), agent=Demonstrator(),
                   overwrite=sys.argv[3] == "overwrite", progress=False)
except RecordingInterrupted as interrupted:
    print(interrupted)
    sys.exit(130)
print("not interrupted")
"""


@pytest.mark.parametrize(
    ("signal_name", "overwrite", "message", "kept"),
    [
        ("SIGINT", False, "'sig-v0' keeps 1 completed episodes", [50]),
        ("SIGTERM", True, "'sig-v0' is left as it was; the 1 new episodes were discarded", [0, 1]),
    ],
)
def test_a_signal_is_never_lost_and_the_dataset_stays_consistent(
    datasets_path, tmp_path, signal_name, overwrite, message, kept
):
    if overwrite:
        record("sig-v0", episodes=2, seed=0)
    mode = "overwrite" if overwrite else "new"
    child = subprocess.run(
        [sys.executable, "-c", SIGNAL_CHILD, signal_name, "50", mode],
        capture_output=True, text=True, timeout=120, env=child_env(datasets_path), cwd=tmp_path,
    )  # fmt: skip
    assert (child.returncode, child.stdout.strip()) == (130, f"interrupted: dataset {message}")
    assert "Exception ignored" not in child.stderr
    assert seeds("sig-v0") == kept and leftovers(datasets_path) == []


# ------------------------------------------------------------------ conventions


def test_datasets_carry_author_permalink_requirements_and_algorithm_without_warnings(datasets_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        record("psl-gym/fake/teacher-v0", episodes=1)
    assert not [w for w in caught if "minari" in str(w.filename)], [str(w.message) for w in caught]
    metadata = load_dataset("psl-gym/fake/teacher-v0").storage.metadata
    assert metadata["author"] == {AUTHOR} and metadata["author_email"]
    assert metadata["code_permalink"].startswith(("psl-gym", "http"))
    assert metadata["requirements"] == ["psl-gym"] and metadata["algorithm_name"] == "DriveToWall"
    assert metadata["dataset_id"] == "psl-gym/fake/teacher-v0"
    assert "psl-gym/fake/teacher-v0" in minari.list_local_datasets()
    assert {"psl-gym", "psl-gym/fake"} <= set(list_local_namespaces())


def test_namespaced_and_flat_ids_both_record_and_load(datasets_path):
    record("psl-gym/load/teacher-v0", episodes=1)
    record("load-v0", episodes=2)
    assert seeds("psl-gym/load/teacher-v0") == [0] and seeds("load-v0") == [0, 1]
    assert set(minari.list_local_datasets()) == {"psl-gym/load/teacher-v0", "load-v0"}


def test_a_signal_the_process_ignores_stays_ignored():
    from psl_gym.data.episodes import DeferredInterrupts

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job's SIGINT
    try:
        with DeferredInterrupts():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, signal.SIG_IGN)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
