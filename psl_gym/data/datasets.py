"""Minari datasets of demonstrations: the writer, the loaders and their checks.

Datasets live under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``), with ids in
Minari's namespace style, e.g. ``psl-gym/load/teacher-v0``; flat ids (``load-v0``) work too.

Writing is safe against interruption and against a second writer:

- A new dataset is built in a hidden folder beside its place and renamed into place once its
  first episode is saved, so a crash never leaves a half-made dataset under its id. Each later
  episode is added as soon as it ends, to a copy of the HDF5 file that replaces it once whole,
  and then the metadata: an interruption, even SIGKILL, keeps every completed episode.
- ``overwrite`` builds the whole new dataset beside the old one and swaps it in only when the
  recording is complete; an interrupted overwrite leaves the old dataset as it was, and the new
  episodes are discarded.
- One writer per dataset at a time: a writer holds a lock file ``.NAME.lock`` beside the
  dataset's folder; a second one is refused at once.

Reading checks a dataset's ``metadata.json`` before Minari sees it
(:mod:`psl_gym.data.metadata`). psl-gym never makes an env from an id read from a dataset
(``recover_environment()`` imports the module the spec names); the env id comes from the command
line.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import json
import os
import secrets
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from psl_gym.data.episodes import DeferredInterrupts, EpisodeRecorder
from psl_gym.data.metadata import DATA_FORMAT, check_dataset_metadata, read_metadata
from psl_gym.envs.khepera import DEFAULT_MAX_SPEED
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.errors import FileFormatError, InputError
from psl_gym.fileio import (
    atomic_update,
    check_writable,
    sync_folder,
    sync_tree,
    write_text_atomic,
)

INCOMPLETE = "was interrupted (incomplete dataset); pass --overwrite to replace it"
# what Minari and h5py raise for data they cannot read (a missing array, a bad chunk, ...)
READ_ERRORS = (ValueError, OSError, KeyError, AssertionError, TypeError)
AUTHOR = "psl-gym developers"
REQUIREMENTS = ["psl-gym"]
TELEOP_ALGORITHM = "keyboard"


def _project_metadata() -> tuple[str, str]:
    """The code permalink and contact datasets carry: the package's project URL and author
    e-mail where its metadata gives them, else the package version and its author's name."""
    try:
        metadata = importlib.metadata.metadata("psl-gym")
        version = importlib.metadata.version("psl-gym")
    except importlib.metadata.PackageNotFoundError:
        return "psl-gym", AUTHOR
    urls = [entry.partition(",")[2].strip() for entry in metadata.get_all("Project-URL") or []]
    permalink = next((url for url in urls if url), None) or metadata.get("Home-page")
    return permalink or f"psl-gym=={version}", metadata.get("Author-email") or AUTHOR


CODE_PERMALINK, AUTHOR_EMAIL = _project_metadata()


def check_dataset_id(dataset_id: str) -> str:
    """Minari ids are ``(namespace/)name-vN``; refuse others before any work is done."""
    from minari.dataset.minari_dataset import parse_dataset_id

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):
        raise InputError(
            f"bad dataset id {dataset_id!r}: Minari ids look like 'name-v0' or "
            "'namespace/name-v0' (e.g. 'psl-gym/load/teacher-v0')"
        ) from None
    return dataset_id


def dataset_path(dataset_id: str) -> Path:
    """The folder of a dataset (whether or not it exists)."""
    from minari.storage.datasets_root_dir import get_dataset_path

    return get_dataset_path(check_dataset_id(dataset_id))


def dataset_exists(dataset_id: str) -> bool:
    return dataset_path(dataset_id).exists()


def is_incomplete(path: Path) -> bool:
    """Whether the dataset folder at ``path`` is one an interrupted recording left: no
    metadata, or hdf5 metadata without data or without a single episode."""
    metadata_path = path / "data" / "metadata.json"
    if not metadata_path.is_file():
        return True
    try:
        metadata = read_metadata(metadata_path)
    except FileFormatError:
        return False  # damaged rather than unfinished: the loader says what is wrong
    if not isinstance(metadata, dict) or metadata.get("data_format") != DATA_FORMAT:
        return False
    no_data = not (path / "data" / "main_data.hdf5").is_file()
    return no_data or metadata.get("total_episodes") == 0


# ------------------------------------------------------------------ writing


class DatasetWriter:
    """Saves episodes to a Minari dataset one at a time; creates it with the first episode.

    Use it as a context manager (or call :meth:`close`): leaving the block normally completes
    the dataset (swaps an ``overwrite`` in), leaving it with an exception discards an unfinished
    overwrite and keeps the episodes added to a new or appended dataset. The writer holds the
    dataset's lock from its creation to :meth:`close`.
    """

    def __init__(
        self,
        dataset_id: str,
        env: Any,
        *,
        overwrite: bool = False,
        append: bool = False,
        algorithm_name: str = "scripted-teacher",
        description: str = "psl-gym demonstrations",
    ) -> None:
        """``append``: add to an existing dataset of the same env instead of refusing it."""
        self.dataset_id = check_dataset_id(dataset_id)
        self.path = dataset_path(dataset_id)
        self.env = env
        self.algorithm_name = algorithm_name
        self.description = description
        self.dataset: Any = None
        self.episodes = 0  # added by this writer
        self.replacing = False  # an overwrite, built in a staging folder until close()
        self._staging: Path | None = None
        self._failed = False  # the last add raised
        self._lock = _acquire_lock(self.dataset_id, self.path)
        try:
            self._open(overwrite=overwrite, append=append)
        except BaseException:
            self._lock.release()
            raise

    def _open(self, *, overwrite: bool, append: bool) -> None:
        _recover_leftovers(self.path)
        if not self.path.exists():
            return
        if append and not is_incomplete(self.path):
            if (self.path / "data").is_symlink():  # refused before any episode is played
                raise InputError(
                    f"dataset {self.dataset_id!r}: its data folder {self.path / 'data'} is a "
                    "symlink; psl-gym does not write through symlinks"
                )
            for name in ("main_data.hdf5", "metadata.json"):
                check_writable(self.path / "data" / name)
            self.dataset = load_dataset(self.dataset_id)
            _write_atomically(self.dataset.storage)
            check_dataset_env(self.dataset, self.env)
            # The dataset's spec says how its normalized actions map to wheel speeds.
            recorded = dataset_max_speed(self.dataset)
            speed = getattr(self.env.unwrapped, "max_speed", None)
            if speed is not None and speed != recorded:
                raise InputError(
                    f"dataset {self.dataset_id!r} was recorded at max_speed={recorded}, not "
                    f"{speed}: its actions would stand for other wheel speeds"
                )
            _drop_unsaved_episodes(self.dataset.storage)
        elif overwrite:
            self.replacing = True
        elif is_incomplete(self.path):
            raise InputError(f"dataset {self.dataset_id!r} {INCOMPLETE}")
        else:
            raise InputError(
                f"dataset {self.dataset_id!r} already exists (pass --overwrite to replace it)"
            )

    def add(self, recorder: EpisodeRecorder) -> None:
        """Save one episode; an interrupt during the save takes effect once it is saved."""
        if self._lock is None:
            raise ValueError(f"the writer of dataset {self.dataset_id!r} is closed")
        buffer = recorder.to_buffer()
        with DeferredInterrupts():
            if self.dataset is None and not self.replacing and self.path.exists():
                self.dataset = self._published()  # a first add failed once it had published
            if self._failed:  # an add that failed after its episode went in (its metadata not)
                _drop_unsaved_episodes(self.dataset.storage)
                self._failed = False
            try:
                if self.dataset is None:
                    self.dataset = self._create(buffer)
                else:
                    self.dataset.update_dataset_from_buffer([buffer])
            except BaseException:
                self._failed = self.dataset is not None
                raise
            self.episodes += 1

    def _create(self, buffer: Any) -> Any:
        """A new dataset of ``buffer`` in a staging folder; moved into place unless replacing."""
        from minari import MinariDataset, __version__
        from minari.dataset.minari_storage import MinariStorage

        _ensure_namespace(self.dataset_id)
        if self._staging is not None:  # left by a first add that failed
            shutil.rmtree(self._staging, ignore_errors=True)
        self._staging = _beside(self.path, "partial")
        (self._staging / "data").mkdir(parents=True)
        spec = getattr(self.env, "spec", None)
        storage = MinariStorage.new(
            self._staging / "data",
            observation_space=self.env.observation_space,
            action_space=self.env.action_space,
            env_spec=spec,
            data_format=DATA_FORMAT,
        )
        metadata: dict[str, Any] = {
            "dataset_id": self.dataset_id,
            "algorithm_name": self.algorithm_name,
            "author": {AUTHOR},
            "author_email": {AUTHOR_EMAIL},
            "code_permalink": CODE_PERMALINK,
            "description": self.description,
            "requirements": list(REQUIREMENTS),
            "minari_version": __version__,
        }
        if spec is not None:
            with contextlib.suppress(TypeError):  # kwargs JSON cannot hold: no eval spec
                metadata["eval_env_spec"] = spec.to_json()
        storage.update_metadata(metadata)
        storage.update_episodes([buffer])
        if self.replacing:
            return MinariDataset(storage)
        sync_tree(self._staging)
        os.rename(self._staging, self.path)  # the lock is held and the place was free
        sync_folder(self.path.parent)
        self._staging = None
        return self._published()

    def _published(self) -> Any:
        """The dataset now under its id, whose later episodes replace its file whole."""
        dataset = load_dataset(self.dataset_id)
        _write_atomically(dataset.storage)
        return dataset

    def close(self, commit: bool = True) -> None:
        """Finish: ``commit`` swaps an overwrite in; without it an overwrite is discarded and
        the old dataset stays. Releases the lock. Closing twice does nothing."""
        if self._lock is None:
            return
        try:
            with DeferredInterrupts():
                if self._staging is not None and commit and self.replacing:
                    _swap_in(self._staging, self.path)
                    self._staging = None
                    self.dataset = load_dataset(self.dataset_id)
                elif self._staging is not None:
                    shutil.rmtree(self._staging, ignore_errors=True)
                    self._staging = None
                    self.dataset = None
        finally:
            self._lock.release()
            self._lock = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, kind: Any, error: Any, traceback: Any) -> None:
        self.close(commit=kind is None)

    def interruption_message(self) -> str:
        """What an interruption left, for the user (after :meth:`close` without commit)."""
        if self.replacing:
            return (
                f"interrupted: dataset {self.dataset_id!r} is left as it was; the "
                f"{self.episodes} new episodes were discarded"
            )
        if self.dataset is None:
            return f"interrupted before the first episode was saved: no dataset {self.dataset_id!r}"
        return (
            f"interrupted: dataset {self.dataset_id!r} keeps {self.dataset.total_episodes} "
            "completed episodes"
        )


def _acquire_lock(dataset_id: str, path: Path) -> Any:
    """The dataset's lock (``.NAME.lock`` beside its folder), taken without waiting."""
    from filelock import FileLock, Timeout

    lock_path = path.parent / f".{path.name}.lock"
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    check_writable(lock_path)  # a symlink there could make the lock truncate another file
    lock = FileLock(lock_path, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise InputError(
            f"dataset {dataset_id!r} is being written by another psl-gym process (it holds "
            f"{lock_path}); wait until it ends"
        ) from None
    return lock


def _beside(path: Path, kind: str) -> Path:
    """A new hidden name ``.NAME.KIND-RANDOM`` beside ``path`` (Minari lists no hidden folder)."""
    return path.parent / f".{path.name}.{kind}-{secrets.token_hex(4)}"


def _swap_in(staging: Path, path: Path) -> None:
    """Put the complete dataset at ``staging`` in the place of the one at ``path``."""
    sync_tree(staging)  # its episodes went in place, perhaps still in the page cache
    old = _beside(path, "old")
    os.rename(path, old)
    try:
        os.rename(staging, path)
    except BaseException:
        os.rename(old, path)
        raise
    sync_folder(path.parent)  # the new dataset in place on disk before the old one goes
    shutil.rmtree(old, ignore_errors=True)


def _recover_leftovers(path: Path) -> None:
    """Clean up after a writer that died (the lock is held): a staging folder goes; an old
    dataset that a swap had moved aside goes back if nothing took its place; the temporary
    copies of its files (``.NAME.RANDOM.tmp``, :mod:`psl_gym.fileio`) go."""
    for temporary in (path / "data").glob(".*.tmp"):
        temporary.unlink(missing_ok=True)
    for leftover in sorted(path.parent.glob(f".{path.name}.*-*")):
        if not leftover.is_dir():
            continue
        if leftover.name.startswith(f".{path.name}.old-") and not path.exists():
            os.rename(leftover, path)
        elif leftover.name.startswith((f".{path.name}.old-", f".{path.name}.partial-")):
            shutil.rmtree(leftover, ignore_errors=True)


def _write_atomically(storage: Any) -> None:
    """Make ``storage`` (Minari's HDF5 storage) add episodes and write its metadata atomically.

    Minari changes both files in place. Its ``update_metadata`` rewrites ``metadata.json``
    (``open("w")`` + ``json.dump``), and its ``update_episodes`` appends to
    ``main_data.hdf5``, which HDF5 does not keep consistent across a crash: SIGKILL in the
    middle of an append left a file that no reader could open, with every episode in it
    (docs/experiments.md, 2026-12-21 23:30). So an episode goes into a copy of the HDF5 file
    that replaces it once whole, and then the metadata counts it. A crash between the two
    leaves an uncounted episode, which the next writer drops (:func:`_drop_unsaved_episodes`).
    """
    add_episodes = storage.update_episodes
    storage.update_metadata = lambda metadata: _update_metadata(storage, metadata)
    storage.update_episodes = lambda buffers: _update_episodes(storage, add_episodes, buffers)


def _update_episodes(storage: Any, add_episodes: Any, buffers: Any) -> None:
    """Minari's ``update_episodes`` (``add_episodes``) on a copy of the storage's HDF5 file
    (:func:`psl_gym.fileio.atomic_update`), then its metadata; Minari's private ``_file_path``
    (minari 0.5) is where it writes."""
    main, write_metadata = storage._file_path, storage.update_metadata
    counts: dict[str, Any] = {}
    with atomic_update(main) as copy:
        storage._file_path, storage.update_metadata = copy, counts.update
        try:
            add_episodes(buffers)  # its counts wait until the episodes are in place
        finally:
            storage._file_path, storage.update_metadata = main, write_metadata
    counts["dataset_size"] = storage.get_size()  # without the copy, now gone
    write_metadata(counts)


def _update_metadata(storage: Any, metadata: dict[str, Any]) -> None:
    """Minari's ``update_metadata`` (the saved metadata updated with ``metadata``; here only the
    counts and size of ``update_episodes``), written to a temporary file, synced and renamed
    over ``metadata.json`` (:func:`psl_gym.fileio.atomic_output`)."""
    path = Path(storage.data_path) / "metadata.json"
    saved = read_metadata(path)
    saved.update(metadata)
    write_text_atomic(path, json.dumps(saved, default=_json_default))


def _drop_unsaved_episodes(storage: Any) -> None:
    """Delete the HDF5 episodes past the metadata's ``total_episodes`` (in a copy that replaces
    the file): an add that died before its metadata was written leaves one, and Minari would
    number the next episode after it and take it into the dataset without counting its steps."""
    import h5py

    def unsaved(file: Any) -> list[str]:
        return [
            name
            for name in file
            if name.startswith("episode_")
            and name.removeprefix("episode_").isdigit()
            and int(name.removeprefix("episode_")) >= storage.total_episodes
        ]

    main = Path(storage.data_path) / "main_data.hdf5"
    with h5py.File(main, "r") as file:
        if not unsaved(file):
            return
    with atomic_update(main) as copy, h5py.File(copy, "a") as file:
        for name in unsaved(file):
            del file[name]


def _json_default(value: Any) -> Any:
    """Sets (Minari's authors and e-mails) as lists, as Minari writes them."""
    if isinstance(value, set):
        return sorted(value)
    raise TypeError(f"Object of type {type(value)} is not JSON serializable")


def _ensure_namespace(dataset_id: str) -> None:
    """Create the id's Minari namespace (and its parents) if it does not exist yet."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.namespace import create_namespace, list_local_namespaces

    namespace = parse_dataset_id(dataset_id)[0]
    if namespace is not None and namespace not in list_local_namespaces():
        with contextlib.suppress(ValueError):  # another process made it meanwhile
            create_namespace(namespace, description="psl-gym demonstrations")


# ------------------------------------------------------------------ reading


@dataclass
class Demonstrations:
    """Episodes of one or more datasets, with the robot settings they were recorded with."""

    episodes: list[Any]  # minari EpisodeData
    max_speeds: list[int]  # per episode: the recording env's max_speed (native units)
    env_ids: list[str]  # the datasets' envs, each once, in order
    observation_space: Any
    action_space: Any
    episode_env_ids: list[str] = dataclasses.field(default_factory=list)  # per episode, where known

    @property
    def max_speed(self) -> int:
        return max(self.max_speeds)


def load_dataset(dataset_id: str) -> Any:
    """``minari.load_dataset`` with a clear error for a missing, unfinished or damaged dataset
    (its metadata is checked first, see :func:`check_dataset_metadata`)."""
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    path = dataset_path(dataset_id)
    if not path.exists():
        raise InputError(
            f"no dataset {dataset_id!r} in {get_dataset_path()} (set MINARI_DATASETS_PATH, "
            "or record one with 'psl-gym record')"
        )
    if is_incomplete(path):
        raise InputError(f"dataset {dataset_id!r} {INCOMPLETE}")
    check_dataset_metadata(dataset_id, path)
    try:
        return minari.load_dataset(dataset_id)
    except (ValueError, OSError, KeyError, AssertionError, TypeError) as exc:
        raise InputError(f"dataset {dataset_id!r} cannot be read: {exc}") from None


def dataset_env_id(dataset: Any) -> str | None:
    return None if dataset.env_spec is None else dataset.env_spec.id


def dataset_max_speed(dataset: Any) -> int:
    """The ``max_speed`` (native units) of the env the dataset was recorded on."""
    kwargs = {} if dataset.env_spec is None else dataset.env_spec.kwargs
    return int(kwargs.get("max_speed", DEFAULT_MAX_SPEED))


def check_dataset_spaces(dataset: Any, observation: Any, action: Any, against: str) -> None:
    """Refuse a dataset whose spaces differ from ``against``'s (an env or agent)."""
    for kind, mine, theirs in (
        ("observation", dataset.observation_space, observation),
        ("action", dataset.action_space, action),
    ):
        if mine != theirs:
            raise InputError(
                f"dataset {dataset.spec.dataset_id!r} (recorded on {dataset_env_id(dataset)}) "
                f"has {kind} space {mine}, but {against} has {theirs}"
            )


def check_dataset_env(dataset: Any, env: Any) -> None:
    """Refuse a dataset recorded on another env id or with other spaces than ``env``."""
    env_id = env.spec.id if env.spec is not None else None
    check_dataset_env_id(dataset, env_id)
    check_dataset_spaces(dataset, env.observation_space, env.action_space, env_id)


def check_dataset_env_id(dataset: Any, env_id: str | None) -> None:
    """Refuse a dataset recorded on another env id than ``env_id`` (before any env is made)."""
    if dataset_env_id(dataset) != env_id:
        raise InputError(
            f"dataset {dataset.spec.dataset_id!r} was recorded on {dataset_env_id(dataset)}, "
            f"not on {env_id}"
        )


def load_demonstrations(dataset_ids: Sequence[str]) -> Demonstrations:
    """Every episode of the datasets; all must have the Khepera spaces of psl-gym."""
    if not dataset_ids:
        raise InputError("no dataset given")
    episodes: list[Any] = []
    max_speeds: list[int] = []
    env_ids: list[str] = []
    episode_env_ids: list[str] = []
    for dataset_id in dataset_ids:
        dataset = load_dataset(dataset_id)
        check_dataset_spaces(dataset, observation_space(), action_space(), "the Khepera II")
        new = read_episodes(dataset_id, dataset)
        if not new:
            raise InputError(f"dataset {dataset_id!r} has no episodes")
        episodes += new
        max_speeds += [dataset_max_speed(dataset)] * len(new)
        env_id = dataset_env_id(dataset)
        if env_id is not None and env_id not in env_ids:
            env_ids.append(env_id)
        episode_env_ids += [env_id or ""] * len(new)
    return Demonstrations(
        episodes, max_speeds, env_ids, observation_space(), action_space(), episode_env_ids
    )


def read_episodes(dataset_id: str, dataset: Any) -> list[Any]:
    """Every episode of ``dataset``, each checked as it is read (the metadata checks look at the
    file's layout only): a damaged episode (an array missing from the HDF5 data, observations
    not one more than actions, rows not of the dataset's spaces) is an :class:`InputError`
    naming the dataset and the episode, not a traceback in a learner."""
    indices = [int(index) for index in dataset.episode_indices]
    episodes: list[Any] = []
    problem: Any = None
    try:
        for episode in dataset.iterate_episodes(indices):
            problem = _episode_problem(episode, dataset)
            if problem is not None:
                break
            episodes.append(episode)
    except READ_ERRORS as exc:
        problem = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    if problem is not None:
        raise InputError(
            f"dataset {dataset_id!r} has a damaged episode {indices[len(episodes)]} "
            f"({Path(dataset.storage.data_path) / 'main_data.hdf5'}): {problem}"
        )
    return episodes


def _episode_problem(episode: Any, dataset: Any) -> str | None:
    """What is wrong with the arrays of one episode: their shapes, and values that are not
    finite or outside the dataset's space (a learner would fail on them mid-training)."""
    for kind, rows, space in (
        ("observations", episode.observations, dataset.observation_space),
        ("actions", episode.actions, dataset.action_space),
    ):
        shape = getattr(space, "shape", None)
        if not isinstance(rows, np.ndarray) or rows.dtype.kind not in "biuf":
            return f"its {kind} are no array of numbers"
        if shape is not None and (rows.ndim != len(shape) + 1 or rows.shape[1:] != shape):
            return f"its {kind} have shape {rows.shape}, not (steps, {', '.join(map(str, shape))})"
        bad = ~np.isfinite(rows)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            return f"its {kind} hold a value that is not finite (NaN or infinite) in row {row}"
        low, high = getattr(space, "low", None), getattr(space, "high", None)
        bad = False if low is None or high is None else (rows < low) | (rows > high)
        if np.any(bad):
            row = int(np.argwhere(bad)[0][0])
            return (
                f"its {kind} hold a value outside the dataset's space "
                f"({np.min(low):g} to {np.max(high):g}) in row {row}"
            )
    steps = len(episode.actions)
    if len(episode.observations) != steps + 1:
        return (
            f"it has {len(episode.observations)} observations and {steps} actions; an episode "
            "has one more observation than actions"
        )
    for kind in ("rewards", "terminations", "truncations"):
        if np.shape(getattr(episode, kind))[:1] != (steps,):
            return f"it has {steps} actions but {kind} of shape {np.shape(getattr(episode, kind))}"
    return None
