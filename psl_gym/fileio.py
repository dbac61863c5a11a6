"""Safe, versioned files: JSON (optionally gzip-compressed), written atomically, never pickle.

Every file psl-gym writes is one JSON object with a ``format`` (what kind of file it is) and a
``version``; readers check both, so a file of another kind or version is refused with a message
that names the file and the problem. JSON cannot run code when it is loaded.

Reading is guarded, since a file may come from anyone: only a regular file is read, at most
``MAX_INFLATED_BYTES`` of it once gunzipped (a gzip bomb stops there), JSON nested at most
``MAX_JSON_DEPTH`` deep, numbers of at most ``MAX_NUMBER_CHARS`` characters and finite. Writing
goes only to a regular file (or a new one), through a temporary file beside it, so the old file
stays whole until the new one is complete; an existing file keeps its mode.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "example.json.gz"
>>> write_json_atomic(path, {"answer": 42}, file_format="example", version=1)
>>> read_json(path, file_format="example", versions={1})["answer"]
42
"""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import re
import secrets
import shutil
import stat
import zlib
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import IO, Any

from psl_gym.errors import FileFormatError, NotARegularFileError

GZIP_MAGIC = b"\x1f\x8b"
# What a file may hold once gunzipped. The largest real one, a Task 4 agent, holds under 1 MB;
# Python's json takes up to 24 bytes of memory per byte of text (a list of empty objects), so
# 64 MiB keeps a hostile file under about 1.6 GB.
MAX_INFLATED_BYTES = 64 * 2**20
MAX_JSON_DEPTH = 64  # psl-gym's files nest about 8 deep
MAX_NUMBER_CHARS = 64  # a float's repr has at most 24; Python refuses ints of 4300 digits
READ_CHUNK_BYTES = 2**20

_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)
_NOT_BRACKETS = bytes(sorted(set(range(256)) - set(b"[]{}")))
_INNERMOST_PAIR = re.compile(rb"\[\]|\{\}")


# ------------------------------------------------------------------ writing


def check_writable(path: str | os.PathLike) -> os.stat_result | None:
    """The ``lstat`` of the regular file at ``path``, or None if there is none;
    :class:`NotARegularFileError` for a symlink, device, fifo, socket or folder there."""
    try:
        status = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(status.st_mode):
        raise NotARegularFileError(path, _kind(status.st_mode))
    return status


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISLNK, "symlink"),
        (stat.S_ISDIR, "folder"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISFIFO, "fifo"),
        (stat.S_ISSOCK, "socket"),
    ):
        if test(mode):
            return name
    return "special file"


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """A binary stream whose bytes replace ``path`` only when the block ends without error.

    The bytes go to a temporary file in the same folder, are synced to disk and renamed over
    ``path`` (so a crash leaves the old file or the new one, never half of one). A new file gets
    the mode ``open()`` would give it (0666 less the umask); an existing one keeps its mode.
    Raises :class:`NotARegularFileError` if ``path`` is a symlink, device, fifo or folder.
    """
    path = Path(path)
    try:
        old = check_writable(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = _create_beside(path)
    except NotARegularFileError:
        raise
    except OSError as exc:  # name the file asked for, not the temporary one
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            if old is not None:
                _take_mode(stream.fileno(), old)
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        _replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_update(path: str | os.PathLike) -> Iterator[Path]:
    """The path of a copy of the existing file ``path``, to change by name (h5py opens files by
    name); the copy replaces ``path`` as in :func:`atomic_output` only when the block ends
    without error, so a crash in the middle of the change leaves ``path`` as it was.

    Costs one copy of the file per update. Raises :class:`NotARegularFileError` as
    :func:`atomic_output` does, and ``FileNotFoundError`` if ``path`` does not exist.
    """
    path = Path(path)
    old = check_writable(path)
    if old is None:
        raise FileNotFoundError(f"cannot update {path}: no such file")
    try:
        handle, temporary = _create_beside(path)
    except OSError as exc:  # name the file asked for, not the temporary one
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        try:
            with os.fdopen(handle, "wb") as stream, open(path, "rb") as source:
                _take_mode(stream.fileno(), old)
                shutil.copyfileobj(source, stream)
        except OSError as exc:  # a full disk: the copy did not fit
            raise OSError(exc.errno, f"cannot update {path}: {exc.strerror or exc}") from None
        yield temporary
        with open(temporary, "rb+") as stream:  # the change on disk before the rename
            os.fsync(stream.fileno())
        _replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _take_mode(descriptor: int, old: os.stat_result) -> None:
    """Give the open file the mode (and, where allowed, the owner) of the file it replaces."""
    os.fchmod(descriptor, stat.S_IMODE(old.st_mode))
    if (old.st_uid, old.st_gid) != (os.geteuid(), os.getegid()):
        with contextlib.suppress(OSError):  # only root may give a file away
            os.fchown(descriptor, old.st_uid, old.st_gid)


def _replace(temporary: Path, path: Path) -> None:
    """Rename the complete ``temporary`` over ``path``, durably."""
    check_writable(path)  # made a symlink or folder meanwhile: leave it alone
    os.replace(temporary, path)
    sync_folder(path.parent)


def _create_beside(path: Path) -> tuple[int, Path]:
    """A new file ``.NAME.RANDOM.tmp`` beside ``path``, created as ``open()`` would (umask)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    while True:
        temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(temporary, flags, 0o666), temporary
        except FileExistsError:
            continue


def sync_tree(folder: str | os.PathLike) -> None:
    """Put every file under ``folder`` and the folders themselves on disk (where the system
    allows it), before a rename publishes them: written in place, they may still be in the
    page cache, and a power cut after the rename would leave them empty."""
    folder = Path(folder)
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.is_symlink():
            with contextlib.suppress(OSError), open(path, "rb") as stream:
                os.fsync(stream.fileno())
        elif path.is_dir() and not path.is_symlink():
            sync_folder(path)
    sync_folder(folder)


def sync_folder(folder: str | os.PathLike) -> None:
    """Make a rename in ``folder`` durable (where the system allows it)."""
    with contextlib.suppress(OSError):
        descriptor = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` as :func:`atomic_output` does."""
    with atomic_output(path) as stream:
        stream.write(data)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` as :func:`atomic_output` does."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(
    path: str | os.PathLike,
    payload: dict[str, Any],
    *,
    file_format: str,
    version: int,
    compress: bool | None = None,
) -> None:
    """Write ``payload`` with its ``format`` and ``version`` to ``path`` atomically.

    ``compress`` defaults to whether the name ends in ``.gz``. Nothing is written if the payload
    cannot be stored (``ValueError``, e.g. NaN) or ``path`` is no regular file.
    """
    path = Path(path)
    if compress is None:
        compress = path.suffix == ".gz"
    document = {"format": file_format, "version": version, **payload}
    data = json.dumps(document, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if compress:
        data = gzip.compress(data, compresslevel=6, mtime=0)
    write_bytes_atomic(path, data)


# ------------------------------------------------------------------ reading


def read_bytes(path: str | os.PathLike, *, limit: int | None = None) -> bytes | bytearray:
    """The content of the regular file at ``path``, gunzipped if it is gzip data.

    At most ``limit`` bytes (default ``MAX_INFLATED_BYTES``) are read or inflated; a bigger file,
    or one that is no regular file (a fifo would block, a device never end), is a
    :class:`FileFormatError` naming it.
    """
    limit = MAX_INFLATED_BYTES if limit is None else limit
    path = Path(path)
    try:
        descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise FileFormatError(path, "no such file") from None
    except OSError as exc:
        raise FileFormatError(path, f"cannot be read ({exc.strerror or exc})") from None
    try:
        with os.fdopen(descriptor, "rb") as stream:
            mode = os.fstat(stream.fileno()).st_mode
            if not stat.S_ISREG(mode):
                raise FileFormatError(path, f"cannot be read: is a {_kind(mode)}, not a file")
            data = stream.read(limit + 1)
    except OSError as exc:
        raise FileFormatError(path, f"cannot be read ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise FileFormatError(path, f"is larger than {limit} bytes")
    if data.startswith(GZIP_MAGIC):
        data = _gunzip(data, path, limit)
    return data


def _gunzip(data: bytes, path: Path, limit: int) -> bytearray:
    """Inflate gzip ``data`` (one or more members), stopping once past ``limit`` bytes."""
    out = bytearray()
    pending = data
    try:
        while pending:
            if not pending.startswith(GZIP_MAGIC):
                raise FileFormatError(path, "corrupt gzip data (trailing garbage)")
            inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
            while not inflater.eof:
                if not pending:
                    raise FileFormatError(path, "corrupt gzip data (truncated)")
                out += inflater.decompress(pending, min(READ_CHUNK_BYTES, limit + 1 - len(out)))
                if len(out) > limit:
                    out.clear()  # an error's traceback keeps this frame, not the bytes
                    raise FileFormatError(path, f"inflates to more than {limit} bytes")
                pending = inflater.unconsumed_tail
            pending = inflater.unused_data
    except zlib.error as exc:  # a damaged deflate stream, header or checksum
        raise FileFormatError(path, f"corrupt gzip data ({exc})") from None
    return out  # not copied to bytes: it may be hundreds of MB


def parse_json(data: bytes | bytearray, path: str | os.PathLike, *, nonfinite: bool = False) -> Any:
    """The JSON value of UTF-8 ``data``, within the depth and number bounds of this module;
    :class:`FileFormatError` naming ``path`` and the problem for anything else.

    ``nonfinite``: accept ``NaN``, ``Infinity`` and ``-Infinity`` (Python's JSON for the bounds
    of a space), which psl-gym's own files never hold.
    """
    try:
        value = json.loads(
            data.decode("utf-8"),
            parse_int=_parse_int,
            parse_float=_parse_float_or_infinite if nonfinite else _parse_float,
            parse_constant=float if nonfinite else _refuse_constant,
        )
    except UnicodeDecodeError as exc:
        raise FileFormatError(path, f"invalid JSON: not UTF-8 ({exc})") from None
    except RecursionError:
        raise FileFormatError(path, f"invalid JSON: nested deeper than {MAX_JSON_DEPTH}") from None
    except ValueError as exc:  # JSONDecodeError, or a number refused below
        raise FileFormatError(path, f"invalid JSON: {exc}") from None
    if _depth_exceeds(data, MAX_JSON_DEPTH):
        raise FileFormatError(path, f"invalid JSON: nested deeper than {MAX_JSON_DEPTH}")
    return value


def _parse_int(text: str) -> int:
    _check_length(text)
    return int(text)


def _parse_float(text: str) -> float:
    number = _parse_float_or_infinite(text)
    if number in (float("inf"), float("-inf")):
        raise ValueError(f"number {text} is out of range")
    return number


def _parse_float_or_infinite(text: str) -> float:
    _check_length(text)
    return float(text)


def _check_length(text: str) -> None:
    if len(text) > MAX_NUMBER_CHARS:
        raise ValueError(f"a number of {len(text)} characters (at most {MAX_NUMBER_CHARS})")


def _refuse_constant(text: str) -> Any:
    raise ValueError(f"{text} is not a JSON number")


def _depth_exceeds(data: bytes | bytearray, limit: int) -> bool:
    """Whether valid JSON ``data`` nests deeper than ``limit`` (scanned at C speed: strings
    dropped, then the innermost bracket pairs peeled off once per level)."""
    brackets = _JSON_STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    for _ in range(limit):
        if not brackets:
            return False
        brackets = _INNERMOST_PAIR.sub(b"", brackets)
    return bool(brackets)


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for messages about a file's content."""
    try:
        text = repr(value)
    except RecursionError:  # nested deeper than repr goes: the message must still be made
        return f"a {type(value).__name__} nested too deep to show"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_json(path: str | os.PathLike) -> Any:
    """Any JSON value from ``path``, read as :func:`read_bytes` and :func:`parse_json` do."""
    return parse_json(read_bytes(path), path)


def read_json(
    path: str | os.PathLike,
    *,
    file_format: str,
    versions: Collection[int],
    document: Any = None,
) -> dict[str, Any]:
    """Read a file written by :func:`write_json_atomic`, checking its kind and version.

    ``document``: the file's JSON value where the caller has read it already (it is only
    checked). Raises :class:`FileFormatError` naming the file and the problem.
    """
    if document is None:
        try:
            document = load_json(path)
        except FileFormatError as exc:
            if exc.problem.startswith("invalid JSON"):
                raise FileFormatError(
                    path, f"not a psl-gym {file_format} file: {exc.problem}"
                ) from None
            raise
    if not isinstance(document, dict) or "format" not in document:
        raise FileFormatError(path, f"not a psl-gym {file_format} file: no 'format' field")
    if document["format"] != file_format:
        raise FileFormatError(
            path, f"is a {short_repr(document['format'])} file, expected a {file_format!r} file"
        )
    version = document.get("version")
    if type(version) is not int or version not in versions:  # True == 1, but is no version
        raise FileFormatError(
            path,
            f"{file_format} file version {short_repr(version)} is not supported "
            f"(this psl-gym reads versions {sorted(versions)})",
        )
    return document
