"""Coach an agent: it drives, asks for help where its predictions fail, the teacher takes over,
and PSL learns the teacher's stages on line.

``psl-gym coach KheperaLoad-v0 --agent load.agent.json.gz --out coached.agent.json.gz --episodes
5 --dataset psl-gym/load/coached-v0`` plays 5 episodes (on the layouts the benchmark keeps for
coaching, not those ``evaluate`` plays, unless ``--seed``) with the scripted teacher
(``--teacher teacher``), which takes over where the agent asks (its familiarity below
``--help-threshold``) or where it sees the robot against a wall or stuck, and hands back once
the agent is familiar again. ``--teacher keyboard``: hold tab to take over and steer with the
teleop keys, release tab to hand back, escape to stop (works on ``KheperaSerial-v0``).

The agent file ``--out`` is saved after every episode; the episodes go to the Minari dataset
``--dataset`` (who drove each step: ``infos["driver"]``). Ctrl-C stops after the current step:
``--out`` keeps every completed takeover, the dataset every episode. ``--json`` prints
``{"episodes", "takeovers", "teacher_seconds", "agent_seconds", "successes", ...}``.

Each correction is tested against the demonstrations the agent was trained on (``"corrections"``
counts this run's by what they said: novel, agreed, contradicted). An agent file written before
version 4 holds no demonstrations: its takeovers are learned untested, and a note on stderr
says so.
"""

from __future__ import annotations

import argparse
import json
import sys

from psl_gym.cli.common import (
    CommandError,
    add_env_kwargs_argument,
    episodes_argument,
    placement_prompt,
    seed_argument,
    user_errors,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from psl_gym.experiments.coaching import DEFAULT_HELP_THRESHOLD, DEFAULT_MAX_TAKEOVER_S

    parser.add_argument("env_id", metavar="ENV_ID", help="e.g. KheperaLoad-v0")
    parser.add_argument("--agent", required=True, metavar="IN", help="the PSL agent file")
    parser.add_argument("--out", required=True, metavar="OUT", help="the coached agent's file")
    parser.add_argument(
        "--episodes", type=episodes_argument, default=1, help="episodes to coach (default 1)"
    )
    parser.add_argument(
        "--teacher", choices=("teacher", "keyboard"), default="teacher", help="who takes over"
    )
    parser.add_argument(
        "--seed",
        type=seed_argument,
        default=None,
        help="seed of the first episode (default: the protocol's coaching seeds, not evaluate's)",
    )
    parser.add_argument("--dataset", metavar="ID", help="record the episodes to this dataset")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing dataset")
    parser.add_argument(
        "--help-threshold",
        type=float,
        default=None,
        metavar="F",
        help="familiarity (0..1) below which the agent asks (default: the agent's, else "
        f"{DEFAULT_HELP_THRESHOLD})",
    )
    parser.add_argument(
        "--max-takeover",
        type=float,
        default=DEFAULT_MAX_TAKEOVER_S,
        metavar="SECONDS",
        help=f"the teacher hands back after this long (default {DEFAULT_MAX_TAKEOVER_S:g})",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_env_kwargs_argument(parser)
    parser.add_argument(
        "--any-env",
        action="store_true",
        help="coach the agent on an env it was not trained on (a transfer experiment)",
    )


def run(args: argparse.Namespace) -> int:
    from psl_gym.experiments.coaching import coach_agent

    if args.teacher == "keyboard":
        try:
            import pygame
        except ImportError:
            raise CommandError(
                "--teacher keyboard needs pygame: pip install 'psl-gym[render]'"
            ) from None
        from psl_gym.cli.teleop import check_display

        check_display(pygame)
    with user_errors():
        report = coach_agent(
            args.env_id,
            args.agent,
            args.out,
            episodes=args.episodes,
            teacher=args.teacher,
            seed=args.seed,
            dataset_id=args.dataset,
            help_threshold=args.help_threshold,
            max_takeover_s=args.max_takeover,
            env_kwargs=dict(args.env_kwarg),
            overwrite=args.overwrite,
            any_env=args.any_env,
            before_episode=placement_prompt(args.episodes),
        )
    if not report["tested"]:
        print(
            f"psl-gym coach: {args.agent} holds no demonstrations (as agent files before "
            "version 4), so its takeovers were learned untested; train it again to test them",
            file=sys.stderr,
        )
    if args.json:
        print(json.dumps(report))
    else:
        print(
            f"{report['env_id']}: {report['episodes']} episodes, {report['successes']} successes, "
            f"{report['takeovers']} takeovers ({report['asked']} asked, "
            f"{report['stepped_in']} by the teacher) in {report['takeover_phases']}; teacher "
            f"{report['teacher_seconds']:.1f} s, agent {report['agent_seconds']:.1f} s; "
            f"learned {report['learned_events']} events, saved to {args.out}"
        )
    return 0
