"""Compare PSL, S-Learning and a first-order Markov model on event sequences (paper Fig. 3).

Each learner starts empty and learns every sequence of a case once, in order (each sequence its
own history), predicting each event before it sees it. The command writes ``comparison.csv``
(one row per predicted event: accumulated training errors and model size) and
``comparison.png`` (errors above, model size below, one column per case). Case 3 of the paper,
(Sect. 4.2: the sine) is built in; more cases come from sequence files:

- ``NAME.txt``: one sequence per non-empty line, events separated by white space (strings);
- ``NAME.json`` / ``NAME.json.gz``: ``{"format": "psl-gym-sequences", "version": 1,
  "sequences": [[event, ...], ...]}`` with events as in learner files (lists stand for tuples),
  as :func:`write_sequence_file` writes it.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from psl_gym.cli.common import CommandError, user_errors
from psl_gym.experiments.comparison import (
    CASE3,
    SINE_JITTER_S,
    SINE_SAMPLE_RATE_HZ,
    SLEARNING_MAX_LENGTHS,
    compare_learners,
    read_sequence_file,
    sine_case,
)


def case_name(path: str | os.PathLike) -> str:
    name = Path(path).name
    for suffix in (".gz", ".json", ".txt"):
        name = name.removesuffix(suffix)
    return name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="results/comparison", help="output folder")
    parser.add_argument(
        "--sequence-file",
        action="append",
        default=[],
        metavar="FILE",
        help="a case from a sequence file (.txt or .json[.gz]); repeat for more cases",
    )
    parser.add_argument(
        "--slearning-m",
        type=int,
        action="append",
        metavar="M",
        help=f"S-Learning's maximum length m; repeat for more (default {SLEARNING_MAX_LENGTHS})",
    )
    parser.add_argument("--no-sine", action="store_true", help="leave out the built-in Case 3")
    parser.add_argument("--seed", type=int, default=0, help="seed of Case 3's sampling jitter")
    parser.add_argument(
        "--jitter-s",
        type=float,
        default=SINE_JITTER_S,
        help=f"standard deviation of Case 3's sampling times in s (default {SINE_JITTER_S})",
    )


def run(args: argparse.Namespace) -> int:

    if not 0 <= args.jitter_s < 1 / SINE_SAMPLE_RATE_HZ:
        raise CommandError(f"--jitter-s must be in [0, 0.05) s, got {args.jitter_s}")
    cases: dict[str, list] = {} if args.no_sine else {CASE3: [sine_case(args.seed, args.jitter_s)]}
    with user_errors():  # a bad sequence file, an --out that cannot be written
        for path in args.sequence_file:
            name = case_name(path)
            if name in cases:  # the later file would replace the case
                raise CommandError(f"two cases named {name!r}: rename {path}")
            cases[name] = read_sequence_file(path)
        if not cases:
            raise CommandError("no case to compare: give --sequence-file or drop --no-sine")
        lengths = args.slearning_m or SLEARNING_MAX_LENGTHS
        if any(m < 1 for m in lengths):
            raise CommandError(f"S-Learning's m must be >= 1, got {lengths}")
        if len(set(lengths)) != len(lengths):
            raise CommandError(f"S-Learning's m given twice: {lengths}")
        results = compare_learners(cases, args.out, lengths)
    for result in results:
        print(
            f"{result.case}: {result.learner}: {result.errors} errors of "
            f"{len(result.sizes)} predictions, model size {result.size}"
        )
    print(f"wrote {Path(args.out) / 'comparison.csv'} and {Path(args.out) / 'comparison.png'}")
    return 0
