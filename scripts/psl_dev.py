"""Development figures of the PSL agent under the benchmark's protocol (development layouts;
``--layouts test`` only for final figures, on which nothing is chosen).

Every ``--encoder`` and ``--option`` is passed to the benchmark's PSL trainer, so a variant is
measured exactly as the benchmark would measure it, on the same demonstration sets:

    PYTHONPATH=. python3 scripts/psl_dev.py --sets 2 --rollouts 20 \
        --encoder medium_threshold=170 --encoder close_threshold=400
"""

from __future__ import annotations

import argparse
import json

from psl_gym.cli.common import add_kwargs_argument
from psl_gym.experiments import benchmark, protocol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(protocol.TASKS[:3]))
    parser.add_argument("--agent", default="psl")
    parser.add_argument("--sets", type=int, default=2)
    parser.add_argument("--rollouts", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="run seed: other sets and layouts")
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    parser.add_argument("--workers", type=int, default=None)
    add_kwargs_argument(parser, "--encoder", "an EventEncoder field", "FIELD=VALUE")
    add_kwargs_argument(parser, "--option", "an agent option (JSON)", "NAME=VALUE")
    args = parser.parse_args()
    options = dict(args.option)
    if "fallback" in options and args.agent == "psl":  # the agent's name carries it
        parser.error("the fallback is in the agent's name: --agent psl-repeat or psl-stop")
    if args.encoder:
        options["encoder"] = dict(args.encoder)
    jobs = benchmark.plan(
        args.tasks,
        [args.agent],
        sets=args.sets,
        rollouts=args.rollouts,
        seed=args.seed,
        layouts=args.layouts,
        options={args.agent: options},
    )
    results, interrupt = benchmark.run_jobs(jobs, workers=args.workers)
    if interrupt is not None:  # no figures from part of the jobs
        raise interrupt
    for row in benchmark.summarize(results):
        print(
            json.dumps(
                {
                    "task": row["env_id"],
                    "options": options,
                    "success": round(row["success_rate"], 3),
                    "clean": round(row["clean_success_rate"], 3),
                    "clean_by_set": [round(v, 2) for v in row["clean_by_set"]],
                    "stuck": round(row["stuck_rate"], 3),
                    "contact_per_min": round(row["contact_per_min"], 1),
                    "fallback": row["fallback_rate"] and round(row["fallback_rate"], 3),
                }
            )
        )


if __name__ == "__main__":
    main()
