"""The checks of a Minari dataset's ``metadata.json``, made before Minari reads it.

Minari would allocate ``total_episodes`` indices, build the spaces the file describes and, if
they were missing, make the env its spec names. So its counts, spaces, env spec and
``max_speed`` are checked field by field first, and a damaged or hostile dataset is a clear
:class:`InputError` naming the dataset and the field, not a traceback or an attempt to allocate
terabytes. Agent files read their spaces with :func:`space_from_json` too.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from psl_gym.envs.khepera import check_max_speed
from psl_gym.errors import FileFormatError, InputError
from psl_gym.fileio import parse_json, read_bytes, short_repr

DATA_FORMAT = "hdf5"  # what psl-gym records, and the only format it reads
MAX_EPISODES = 10**6  # per dataset; a paper-scale recording has a few hundred
MAX_STEPS = 10**9
MAX_METADATA_BYTES = 16 * 2**20
MAX_SPACE_ELEMENTS = 2**20  # in one Box or MultiBinary; the Khepera's observation has 8


def check_dataset_metadata(dataset_id: str, path: Path) -> dict[str, Any]:
    """The dataset's ``metadata.json``, checked field by field before Minari reads it.

    Minari would allocate ``total_episodes`` indices, build the spaces it describes and, if
    they were missing, make the env its spec names; each is refused here when it is not what
    psl-gym writes: ``InputError`` naming the dataset and the field.
    """
    metadata_path = path / "data" / "metadata.json"
    try:
        metadata = read_metadata(metadata_path)
    except FileFormatError as exc:
        raise InputError(f"dataset {dataset_id!r} cannot be read: {exc}") from None

    def damaged(field: str, problem: str) -> InputError:
        return InputError(
            f"dataset {dataset_id!r} has damaged metadata ({metadata_path}): {field} {problem}"
        )

    if not isinstance(metadata, dict):
        raise damaged("the file", f"holds a {type(metadata).__name__}, not an object")
    if metadata.get("data_format") != DATA_FORMAT:
        raise damaged("'data_format'", f"is {short_repr(metadata.get('data_format'))}, not 'hdf5'")
    total = _whole_number(metadata.get("total_episodes"), 1, MAX_EPISODES)
    if total is None:
        problem = f"is {short_repr(metadata.get('total_episodes'))}, not 1..{MAX_EPISODES}"
        raise damaged("'total_episodes'", problem)
    if _whole_number(metadata.get("total_steps"), 0, MAX_STEPS) is None:
        raise damaged("'total_steps'", f"is {short_repr(metadata.get('total_steps'))}")
    for field in ("observation_space", "action_space"):  # without them Minari makes the env
        try:
            space_from_json(metadata.get(field))
        except ValueError as exc:
            raise damaged(f"'{field}'", str(exc)) from None
    for field in ("env_spec", "eval_env_spec"):
        if metadata.get(field) is not None:  # no env recorded: checks by env id refuse it
            _check_env_spec(metadata[field], f"'{field}'", damaged)
    for field in ("dataset_id", "minari_version"):
        if not isinstance(metadata.get(field), str):
            raise damaged(f"'{field}'", "must be a string")
    for field in ("algorithm_name", "code_permalink", "description"):
        if field in metadata and not isinstance(metadata[field], str):
            raise damaged(f"'{field}'", "must be a string")
    for field in ("author", "author_email", "requirements"):
        value = metadata.get(field, [])
        if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
            raise damaged(f"'{field}'", "must be a list of strings")
    if not isinstance(metadata.get("jpeg_encoding", True), bool):
        raise damaged("'jpeg_encoding'", "must be true or false")
    present = _episodes_present(dataset_id, path, total - 1)
    if present is not None:
        raise damaged("'total_episodes'", f"is {total}, but the data hold {present} episodes")
    return metadata


def read_metadata(path: Path) -> Any:
    """The JSON of a ``metadata.json`` (Python's JSON, as Minari writes it: NaN allowed)."""
    return parse_json(read_bytes(path, limit=MAX_METADATA_BYTES), path, nonfinite=True)


def _whole_number(value: Any, low: int, high: int) -> int | None:
    """``value`` if it is an int (not a bool) in ``low..high``, else None."""
    if type(value) is int and low <= value <= high:
        return value
    return None


def _check_env_spec(text: Any, field: str, damaged: Any) -> None:
    """An env spec as Minari will read it, and its ``max_speed`` (a Khepera's native units)."""
    from gymnasium.envs.registration import EnvSpec

    if not isinstance(text, str):
        raise damaged(field, "must be a JSON string")
    try:
        spec = parse_json(text.encode("utf-8", "surrogatepass"), field)
    except FileFormatError as exc:
        raise damaged(field, exc.problem) from None
    if not isinstance(spec, dict) or not isinstance(spec.get("id"), str):
        raise damaged(field, "has no env 'id'")
    kwargs = spec.get("kwargs", {})
    if not isinstance(kwargs, dict):
        raise damaged(f"{field} kwargs", "must be an object")
    if "max_speed" in kwargs:
        try:
            check_max_speed(kwargs["max_speed"])
        except ValueError as exc:
            raise damaged(f"{field} kwargs 'max_speed'", str(exc)) from None
    # Minari's own edit for specs of gymnasium 1.0.0
    text = (
        text.replace('"order_enforce": true,', "")
        .replace('"apply_api_compatibility": false,', "")
        .replace('"autoreset": false, ', "")
    )
    try:
        EnvSpec.from_json(text)
    except Exception as exc:  # from_json reports any bad field as ValueError or KeyError
        raise damaged(field, f"is no env spec ({type(exc).__name__}: {exc})") from None


def _episodes_present(dataset_id: str, path: Path, last: int) -> int | None:
    """None if the data hold episodes 0..``last`` (counted and the last one looked up), else
    how many they hold."""
    import h5py

    try:
        with h5py.File(path / "data" / "main_data.hdf5", "r") as file:
            held = len(file.keys())
            return None if held > last and f"episode_{last}" in file else held
    except (OSError, ValueError) as exc:
        raise InputError(f"dataset {dataset_id!r} cannot be read: {exc}") from None


SPACE_DTYPES = {"bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
                "float16", "float32", "float64"}  # fmt: skip


def space_from_json(text: Any) -> Any:
    """The gymnasium space of Minari's JSON form (``minari.serialization``), checked first: a
    Box, Discrete, MultiDiscrete, MultiBinary or a Dict/Tuple of them, each of at most
    ``MAX_SPACE_ELEMENTS`` elements; ``ValueError`` saying what is wrong."""
    from minari.serialization import deserialize_space

    if not isinstance(text, str):
        raise ValueError("must be a space in Minari's JSON form")
    try:
        description = parse_json(text.encode("utf-8", "surrogatepass"), "space", nonfinite=True)
    except FileFormatError as exc:
        raise ValueError(exc.problem) from None
    _check_space(description)
    try:
        with np.errstate(over="raise", invalid="raise"):  # bounds the dtype cannot hold
            return deserialize_space(description)
    except Exception as exc:  # gymnasium reports bad bounds and shapes in many ways
        raise ValueError(f"is no valid space ({type(exc).__name__}: {exc})") from None


def _check_space(description: Any) -> None:
    if not isinstance(description, dict):
        raise ValueError("must describe a space as an object")
    kind = description.get("type")
    if kind in ("Dict", "Tuple"):
        subspaces = description.get("subspaces")
        if kind == "Dict" and isinstance(subspaces, dict):
            subspaces = list(subspaces.values())
        if not isinstance(subspaces, list):
            raise ValueError(f"a {kind} space needs its 'subspaces'")
        for subspace in subspaces:
            _check_space(subspace)
    elif kind in ("Box", "MultiBinary"):
        shape = description.get("shape" if kind == "Box" else "n")
        shape = [shape] if kind == "MultiBinary" and type(shape) is int else shape
        if not isinstance(shape, list) or not all(type(n) is int and n >= 0 for n in shape):
            raise ValueError(f"a {kind} space needs a shape of whole numbers")
        if math.prod(shape) > MAX_SPACE_ELEMENTS:
            raise ValueError(f"a {kind} of shape {short_repr(shape)} is too big")
        if kind == "Box" and not _known_dtype(description.get("dtype")):
            raise ValueError(f"a Box of dtype {short_repr(description.get('dtype'))}")
    elif kind == "MultiDiscrete":
        if not _known_dtype(description.get("dtype")):
            raise ValueError(f"a MultiDiscrete of dtype {short_repr(description.get('dtype'))}")
    elif kind != "Discrete":
        raise ValueError(f"space type {short_repr(kind)} is not one psl-gym reads")


def _known_dtype(dtype: Any) -> bool:
    return isinstance(dtype, str) and dtype in SPACE_DTYPES


__all__ = ["DATA_FORMAT", "check_dataset_metadata", "read_metadata", "space_from_json"]
