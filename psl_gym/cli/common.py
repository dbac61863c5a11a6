"""What every subcommand shares: the user-facing error, seeds, env kwargs."""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import select
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from psl_gym.envs.hardware.protocol import KheperaError
from psl_gym.errors import (
    HANGUP,
    FileFormatError,
    InputError,
    interrupt_for,
    terminal_hung_up,
)

if TYPE_CHECKING:
    from psl_gym.data.episodes import BeforeEpisode


def default_seed(env_id: str) -> int:
    """The first development layout of set 0 for a psl-gym task; 0 for any other env. The
    default ``--seed`` where an agent plays: ``record --seed 0`` made the demonstrations."""
    from psl_gym.experiments import protocol

    if env_id not in protocol.TASKS:
        return 0
    return protocol.layout_seeds(env_id, 0, 1, kind="development")[0]


def placement_prompt(episodes: int) -> BeforeEpisode | None:
    """With a person at the terminal: before each episode on the real robot, stop it and wait
    for Enter while they place it at the start (nothing on the robot can). None where no one
    can answer (stdin not a terminal, or the command runs in the terminal's background)."""
    if not _at_the_terminal():
        return None

    def ask_for_placement(env: Any, index: int, check: Callable[[], None]) -> None:
        from psl_gym.envs.hardware.serial_env import KheperaSerialEnv

        robot = env.unwrapped
        if not isinstance(robot, KheperaSerialEnv):
            return  # a simulated env places its robot itself
        robot.stop()  # an episode's end leaves the wheels turning until the next reset
        check()
        _drop_typed_ahead()  # an Enter pressed during the episode places nothing
        _say_at_the_terminal(
            f"episode {index + 1} of {episodes}: place the robot at the start, then press Enter "
            "(Ctrl-C stops)"
        )
        _wait_for_enter(check)
        check()

    return ask_for_placement


def _at_the_terminal() -> bool:
    """Whether stdin is a terminal this process may read: in its foreground."""
    if sys.stdin is None or not sys.stdin.isatty():
        return False
    if os.name != "posix":
        return True
    try:
        return os.tcgetpgrp(sys.stdin.fileno()) == os.getpgrp()
    except OSError:
        return False


def _say_at_the_terminal(text: str) -> None:
    """``text`` where the person sees it: stderr (above a progress bar), or the terminal itself
    where stderr goes to a file."""
    from tqdm import tqdm

    if os.name != "posix" or (sys.stderr is not None and sys.stderr.isatty()):
        tqdm.write(text, file=sys.stderr)
        return
    try:
        with open("/dev/tty", "w") as terminal:
            print(text, file=terminal)
    except OSError:
        tqdm.write(text, file=sys.stderr)


def _drop_typed_ahead() -> None:
    """Forget what was typed at the terminal so far. A terminal gone stops the command."""
    if os.name == "nt":
        import msvcrt

        while msvcrt.kbhit():
            msvcrt.getwch()
        return
    import termios

    try:
        termios.tcflush(sys.stdin.fileno(), termios.TCIFLUSH)
    except termios.error:  # hung up: no one is there to place the robot
        _stop_for_the_end_of_input(sys.stdin.fileno())


def _wait_for_enter(check: Callable[[], None]) -> None:
    """Wait for Enter, polling: under DeferredInterrupts a Ctrl-C only sets a flag, and a
    blocking read would go on waiting; ``check()`` raises it here, where nothing is half written.
    The end of input (Ctrl-D, the terminal gone) stops the command: no one is there to place
    the robot. Ctrl-C and Ctrl-D typed as bytes (a terminal in raw mode) count as themselves."""
    if os.name == "nt":  # select() takes sockets only there
        import msvcrt

        while True:
            while not msvcrt.kbhit():
                check()
                time.sleep(0.1)
            key = msvcrt.getwch()
            if key in ("\x00", "\xe0"):  # a special key: its scan code comes next
                msvcrt.getwch()
                continue
            check()
            if _answered(key.encode("utf-8", "replace")):
                return
    fd = sys.stdin.fileno()
    while True:
        while not select.select([fd], [], [], 0.25)[0]:
            check()
        try:
            typed = os.read(fd, 1024)  # not readline(): "abc" then Ctrl-D would block it
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise
            typed = b""  # hung up
        check()
        if not typed:
            _stop_for_the_end_of_input(fd)
        if _answered(typed):
            return


def _stop_for_the_end_of_input(fd: int) -> None:
    """No one is there to place the robot: a terminal that hung up ends the command as the
    SIGHUP on its way will (exit 129; output to it dropped), Ctrl-D as Ctrl-C does."""
    if terminal_hung_up(fd):
        raise interrupt_for(HANGUP)
    raise KeyboardInterrupt


def _answered(typed: bytes) -> bool:
    """Whether ``typed`` ends the wait: Enter (True); Ctrl-C, Ctrl-D or Ctrl-Z stop the command
    (KeyboardInterrupt); anything else is no answer (False)."""
    if any(key in typed for key in (b"\x03", b"\x04", b"\x1a")):
        raise KeyboardInterrupt
    return b"\n" in typed or b"\r" in typed


class CommandError(Exception):
    """A user-facing failure: printed as ``psl-gym <command>: <message>``, exit status 2."""


MAX_SEED = 2**32 - 1  # numpy's legacy seeding (SB3 uses it) takes no more
MAX_EPISODES = 1_000_000  # more than a day of 0.1 s stages per episode, at the least
MAX_ENV_KWARG_NESTING = 32  # lists/objects in lists/objects; Python's JSON parser recurses


def seed_argument(text: str) -> int:
    """argparse type of ``--seed``: a whole number 0..2**32 - 1 (gymnasium and numpy refuse a
    negative seed, with a traceback, only once the work has begun)."""
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if not 0 <= seed <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is a whole number from 0 to {MAX_SEED}: {text!r}")
    return seed


def episodes_argument(text: str) -> int:
    """argparse type of ``--episodes``: a whole number 1..MAX_EPISODES (a count beyond any run
    would overflow the progress bar's length with a traceback, after the agent was loaded)."""
    try:
        episodes = int(text)
    except ValueError:
        episodes = 0
    if not 1 <= episodes <= MAX_EPISODES:
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 1 to {MAX_EPISODES}, got {text!r}"
        )
    return episodes


def check_distinct_datasets(dataset_ids: list[str]) -> None:
    """``CommandError`` for a dataset named more than once: its episodes would count twice."""
    repeated = sorted({d for d in dataset_ids if dataset_ids.count(d) > 1})
    if repeated:
        raise CommandError(f"dataset {', '.join(map(repr, repeated))} given more than once")


def json_nesting(text: str) -> int:
    """How deep JSON lists and objects nest in ``text`` (brackets inside strings do not count).

    >>> json_nesting('[1, {"a": [2]}, "[[["]')
    3
    """
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth = max(depth - 1, 0)
    return deepest


def env_kwarg(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (value as JSON when it is JSON, else a string) for argparse.

    JSON nested deeper than ``MAX_ENV_KWARG_NESTING`` is refused: no env takes it, and Python's
    JSON parser would run out of stack on it (``RecursionError``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected key=value, got {text[:80]!r}")
    if json_nesting(value) > MAX_ENV_KWARG_NESTING:
        raise argparse.ArgumentTypeError(
            f"the value of {key} nests lists or objects more than {MAX_ENV_KWARG_NESTING} deep"
        )
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def add_kwargs_argument(parser: Any, flag: str, help: str, metavar: str = "KEY=VALUE") -> None:
    """A repeatable ``flag key=value`` (parsed by :func:`env_kwarg`) collected into a list of
    pairs; ``parser`` may be an argument group."""
    parser.add_argument(
        flag, action="append", type=env_kwarg, default=[], metavar=metavar, help=help
    )


def add_env_kwargs_argument(parser: argparse.ArgumentParser) -> None:
    add_kwargs_argument(
        parser,
        "--env-kwarg",
        "keyword argument for the env (value parsed as JSON if possible); repeatable",
    )


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Turn bad user input into the CLI's ``CommandError`` (message, no traceback): a bad
    dataset, env or agent file, an output path that cannot be written (``OSError``), a serial
    port with no robot that answers (``KheperaError``; the env has stopped the motors). A write
    that failed on a terminal that hung up is the hang-up's, whose SIGHUP may come later (a
    shell passes it on): it ends the command as SIGHUP does."""
    from psl_gym.cli.common import CommandError

    try:
        yield
    except OSError as exc:
        if exc.errno == errno.EIO and any(terminal_hung_up(fd) for fd in (0, 1, 2)):
            raise interrupt_for(HANGUP) from None
        raise CommandError(str(exc)) from None
    except (InputError, FileFormatError, KheperaError) as exc:
        raise CommandError(str(exc)) from None
