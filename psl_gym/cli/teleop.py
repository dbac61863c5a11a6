"""Drive the robot from the keyboard (a pygame window) and record each episode as a demonstration.

``psl-gym teleop KheperaLoad-v0 --dataset my-load-v0``; the keys: :mod:`psl_gym.data.teleop`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from psl_gym.cli.common import (
    CommandError,
    add_env_kwargs_argument,
    episodes_argument,
    seed_argument,
    user_errors,
)
from psl_gym.data.teleop import HEADLESS_VIDEO_DRIVERS, TeleopSession, no_display_reason
from psl_gym.envs.khepera import STAGE_DURATION_S


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("env_id", metavar="ENV_ID", help="e.g. KheperaLoad-v0")
    parser.add_argument("--dataset", required=True, metavar="ID", help="Minari id, e.g. me-v0")
    parser.add_argument("--seed", type=seed_argument, default=0, help="seed of the first episode")
    parser.add_argument(
        "--episodes", type=episodes_argument, default=None, help="stop after N kept episodes"
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    group.add_argument("--append", action="store_true", help="add to an existing dataset")
    parser.add_argument(
        "--fps", type=float, default=1.0 / STAGE_DURATION_S, help="stages per second (0: no wait)"
    )
    add_env_kwargs_argument(parser)


def check_display(pygame: Any) -> None:
    """``CommandError`` at once when the window would not be seen (no display, or SDL's dummy
    or offscreen driver): the session would wait forever for keys no one can press."""
    problem = no_display_reason()
    if problem is None:
        try:
            pygame.display.init()
        except pygame.error as exc:
            problem = str(exc)
        else:
            driver = pygame.display.get_driver()
            if driver in HEADLESS_VIDEO_DRIVERS:
                pygame.display.quit()
                problem = f"SDL chose its {driver!r} video driver, which draws no window"
    if problem is not None:
        raise CommandError(f"teleop needs a display for its window: {problem}")


def run(args: argparse.Namespace) -> int:
    from psl_gym.data.datasets import TELEOP_ALGORITHM, DatasetWriter
    from psl_gym.envs.registration import make_env

    if not args.fps >= 0:  # also refuses NaN
        raise CommandError(f"--fps must be >= 0 (0: no wait), got {args.fps}")
    try:
        import pygame
    except ImportError:
        raise CommandError("teleop needs pygame: pip install 'psl-gym[render]'") from None
    check_display(pygame)
    with user_errors():
        env = make_env(args.env_id, render_mode="rgb_array", **dict(args.env_kwarg))
        writer = None
        try:
            with DatasetWriter(  # an overwrite replaces the old dataset when the session ends
                args.dataset,
                env,
                overwrite=args.overwrite,
                append=args.append,
                algorithm_name=TELEOP_ALGORITHM,
                description=f"keyboard demonstrations of {args.env_id}",
            ) as writer:
                try:
                    session = TeleopSession(
                        env, writer, seed=args.seed, fps=args.fps, max_episodes=args.episodes
                    )
                except pygame.error as exc:  # no display to open
                    raise CommandError(f"cannot open the teleop window: {exc}") from None
                kept = session.run()
        except KeyboardInterrupt:  # Ctrl-C, SIGTERM or SIGHUP: say what the dataset kept
            if writer is not None:
                print(f"psl-gym teleop: {writer.interruption_message()}", file=sys.stderr)
            raise
        finally:
            env.close()
    print(f"kept {kept} episodes in dataset {args.dataset!r}")
    return 0
