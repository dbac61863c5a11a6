"""The ``psl-gym`` command line.

Each subcommand lives in its own module, which defines ``add_arguments(parser)`` and
``run(args) -> int``; the module's docstring's first line is the subcommand's help. Modules are
imported only to build the parser, and import heavy libraries inside ``run``.

Ctrl-C and SIGTERM (a service manager, ``kill``, a batch system's time limit) stop a command the
same way: ``KeyboardInterrupt`` unwinds it, so motors are stopped and datasets keep every
completed episode; the exit status is 130 for Ctrl-C and 143 (128 + 15) for SIGTERM, as a shell
reports a process those signals killed; SIGHUP (the terminal gone) too, with status 129.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import re
import signal
import sys
import threading
from collections.abc import Iterator

from psl_gym.errors import TERMINATING_SIGNALS, Terminated, interrupt_for, leave_a_lost_terminal

# subcommand -> module that implements it
COMMANDS: dict[str, str] = {
    "compare": "psl_gym.cli.compare",
    "record": "psl_gym.cli.record",
    "teleop": "psl_gym.cli.teleop",
    "coach": "psl_gym.cli.coach",
    "train": "psl_gym.cli.train",
    "evaluate": "psl_gym.cli.evaluate",
    "recognize": "psl_gym.cli.recognize",
    "reproduce": "psl_gym.cli.reproduce",
    "baselines": "psl_gym.cli.baselines",
    "benchmark": "psl_gym.cli.benchmark",
    "virtual-robot": "psl_gym.cli.virtual_robot",
}
EXIT_INTERRUPTED = 130  # 128 + SIGINT


def package_version() -> str:
    """The installed distribution's version (``psl_gym.__version__`` is the same)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("psl-gym")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="psl-gym", description="Predictive Sequence Learning from demonstration."
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"psl-gym {package_version()}",
        help="print the version of psl-gym and exit",
    )
    subparsers = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="COMMAND",
        help="what to do (psl-gym COMMAND -h: its options)",
    )
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        paragraph = " ".join((module.__doc__ or "").strip().split("\n\n")[0].split())
        summary = re.split(r"\.\s+(?=[A-Z])", paragraph + " ")[0].rstrip(". ") + "."  # 1st sentence
        summary = summary.replace("%", "%%")  # argparse formats help strings with %
        sub = subparsers.add_parser(
            name,
            help=summary,
            description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def _raise_terminated(signum: int, frame: object) -> None:
    raise interrupt_for(signum)


@contextlib.contextmanager
def terminations_as_interrupts() -> Iterator[None]:
    """While the block runs, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` (``Terminated``);
    the previous handlers come back afterwards (an ignored one stays ignored: ``nohup``). Only
    the main thread can set a handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {
        number: signal.signal(number, _raise_terminated)
        for number in TERMINATING_SIGNALS
        if signal.getsignal(number) is not signal.SIG_IGN
    }
    try:
        yield
    finally:
        for number, handler in previous.items():  # None: a handler not set from Python
            signal.signal(number, signal.SIG_DFL if handler is None else handler)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``psl-gym``; returns the exit status."""
    command = "psl-gym"
    try:
        with terminations_as_interrupts():
            from psl_gym.cli.common import CommandError

            args = build_parser().parse_args(argv)  # imports every subcommand's module
            command = f"psl-gym {args.command}"
            try:
                return int(args._run(args) or 0)
            except CommandError as exc:
                _last_words(f"{command}: {exc}")
                return 2
    except Terminated as terminated:  # SIGTERM or SIGHUP
        _last_words(f"{command}: terminated ({signal.Signals(terminated.signum).name})")
        return 128 + terminated.signum
    except KeyboardInterrupt:
        _last_words(f"{command}: interrupted")
        return EXIT_INTERRUPTED


def _last_words(message: str) -> None:
    """The message a command ends with, on stderr; where the terminal hung up (its SIGHUP may
    come after the command saw the end of its input), dropped, not a traceback and status 1."""
    leave_a_lost_terminal()
    with contextlib.suppress(OSError):
        print(message, file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
