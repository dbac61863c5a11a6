"""Serve a virtual Khepera II on a pseudo-terminal, backed by a simulated env's world.

The first line printed is the port's path, to pass as ``port=`` to ``KheperaSerial-v0``.
Ctrl-C stops it (exit status 0: the way to end it); SIGTERM and SIGHUP too, with exit status
143 and 129 as for every command, so that a supervisor sees the robot was terminated.
"""

from __future__ import annotations

import argparse
import sys

from psl_gym.cli.common import CommandError, user_errors
from psl_gym.envs.hardware.virtual_robot import DEFAULT_BANNER, VirtualRobot, make_world
from psl_gym.errors import Terminated


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env_id", metavar="ENV_ID", help="the simulated env whose world to use")
    parser.add_argument(
        "--baud", type=int, default=9600, help="line rate to emulate (default 9600)"
    )
    parser.add_argument(
        "--instant", action="store_true", help="reply at once instead of at the baud's byte rate"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the world's layout")
    parser.add_argument(
        "--banner", action="store_true", help="a power-up banner before the first reply"
    )
    parser.add_argument(
        "--stub-world",
        action="store_true",
        help="a bare robot on an empty floor (constant IR) instead of ENV_ID's world",
    )


def run(args: argparse.Namespace) -> int:
    if args.baud <= 0:
        raise CommandError(f"--baud must be positive, got {args.baud}")
    if args.seed < 0:  # gymnasium refuses it, with a traceback
        raise CommandError(f"--seed must be >= 0, got {args.seed}")
    if args.stub_world:
        from psl_gym.envs.hardware.stub_world import StubWorld

        world, env = StubWorld(), None
    else:
        with user_errors():
            world, env = make_world(args.env_id, args.seed)
    robot = VirtualRobot(
        world,
        baud=None if args.instant else args.baud,
        banner=DEFAULT_BANNER if args.banner else None,
    )
    print(robot.port, flush=True)
    rate = "instant" if args.instant else f"{args.baud} baud 8N2"
    print(f"virtual Khepera II on {robot.port} ({rate}); Ctrl-C to stop", file=sys.stderr)
    try:
        robot.serve_forever()
    except Terminated:
        raise  # the command line reports it and exits 143 (SIGTERM) or 129 (SIGHUP)
    except KeyboardInterrupt:
        pass  # Ctrl-C, as the message above says, is how it ends
    finally:
        robot.close()
        if env is not None:
            env.close()
    return 0
