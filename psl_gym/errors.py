"""The errors psl-gym raises for bad input; the command line prints them without a traceback."""

from __future__ import annotations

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


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a service manager, a batch system's time limit), raised as a
    ``KeyboardInterrupt`` so that every Ctrl-C cleanup (motors stopped, datasets consistent)
    runs for it too; the command line exits 143 for it, 130 for Ctrl-C. The real robot's env
    raises it for SIGHUP too (the terminal gone), so that its motors are stopped; ``signum``
    says which signal came."""

    signum: int = signal.SIGTERM


def interrupt_for(signum: int) -> KeyboardInterrupt:
    """The exception a signal becomes: :class:`Terminated` for SIGTERM and SIGHUP, else
    Ctrl-C's."""
    if signum in (signal.SIGTERM, getattr(signal, "SIGHUP", signal.SIGTERM)):
        terminated = Terminated(f"signal {signal.Signals(signum).name}")
        terminated.signum = signum
        return terminated
    return KeyboardInterrupt()
