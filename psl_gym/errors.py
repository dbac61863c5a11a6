"""The errors psl-gym raises for bad input; the command line prints them without a traceback."""

from __future__ import annotations

import errno
import os
import signal


class InputError(ValueError):
    """A dataset, env id, agent or option the user named that cannot be used; the message says
    why."""


class FileFormatError(ValueError):
    """A file psl-gym cannot read: missing, malformed, of another kind or version."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class NotARegularFileError(OSError):
    """An output path that holds a symlink, device, fifo or folder: psl-gym writes only regular
    files, so it never replaces one of those nor writes through it."""

    def __init__(self, path: str | os.PathLike, kind: str) -> None:
        super().__init__(f"{path}: is a {kind}, not a regular file; psl-gym writes only files")
        self.path = str(path)
        self.kind = kind


# What ends a program as SIGTERM does: SIGTERM (kill, timeout, supervisors) and SIGHUP (the
# terminal or ssh session that ran it gone). Windows has SIGTERM only.
TERMINATING_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)
)
HANGUP: int | None = getattr(signal, "SIGHUP", None)  # None on Windows


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a service manager, a batch system's time limit) or SIGHUP (the
    terminal gone), raised as a ``KeyboardInterrupt`` so that every Ctrl-C cleanup (motors
    stopped, datasets consistent) runs for it too; ``signum`` says which came. The command line
    exits 128 + ``signum`` for it (143, 129), 130 for Ctrl-C."""

    signum: int = signal.SIGTERM


def interrupt_for(signum: int) -> KeyboardInterrupt:
    """The exception a signal becomes: :class:`Terminated` for SIGTERM and SIGHUP, else
    Ctrl-C's."""
    if signum in TERMINATING_SIGNALS:
        if signum == HANGUP:
            leave_a_lost_terminal()
        terminated = Terminated(f"signal {signal.Signals(signum).name}")
        terminated.signum = signum
        return terminated
    return KeyboardInterrupt()


def leave_a_lost_terminal() -> None:
    """After SIGHUP, where the terminal is gone every write to it fails (EIO), the command's
    last message and its exit status with it: stdout and stderr on a terminal that hung up go
    to the null device from here on. A live terminal (a ``kill -HUP``) is left as it is.

    It runs inside signal handlers, so it only swaps file descriptors: no flush, which could
    re-enter a write the signal interrupted. (POSIX only, as SIGHUP is.)"""
    for fd in (1, 2):
        try:
            if terminal_hung_up(fd):
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, fd)
                os.close(null)
        except Exception:  # noqa: BLE001  (a handler must not fail: the signal would be lost)
            pass


def terminal_hung_up(fd: int) -> bool:
    """Whether ``fd`` is a terminal that hung up (its attributes can no longer be read); never
    where there is no termios (Windows, which has no SIGHUP either)."""
    try:
        import termios
    except ImportError:
        return False
    try:
        termios.tcgetattr(fd)
    except termios.error as exc:
        return exc.args[0] == errno.EIO
    return False
