"""Development figures of the context agent (development layouts; ``--layouts test`` only for
the final figures, on which nothing is chosen).

For each demonstration set: the time to train all four agents (Tasks 1-3: one context each;
Task 4: Tasks 1-3 as contexts, its demonstration for the upper layer), recognition by the
Task 4 agent of held-out teacher demonstrations (development layout seeds) against the phases:
of Task 4, and of Tasks 1-3 after their first 2 s, online and offline (with hindsight); and the
cost of an act at Task 4 size
against single-library PSL trained on the same demonstrations, both replaying the
observations of one Task 4 teacher episode, in the same run.

    PYTHONPATH=. python3 scripts/contexts_dev.py --sets 3 --held-out 6
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from psl_gym.cli.common import add_kwargs_argument
from psl_gym.data.datasets import Demonstrations
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import fit_contexts, recognize_demonstrations
from psl_gym.experiments.training import fit_psl


def act_cost_us(agent, observations: np.ndarray, repeats: int) -> float:
    """Mean microseconds per stage of ``agent.predict`` over the observations, best of runs."""
    best = float("inf")
    for _ in range(repeats):
        state = None
        started = time.perf_counter()
        for index, observation in enumerate(observations):
            _, state = agent.predict(observation, state, episode_start=np.array([index == 0]))
        best = min(best, (time.perf_counter() - started) / len(observations) * 1e6)
    return best


def subset(demos: Demonstrations, env_id: str) -> Demonstrations:
    keep = [i for i, e in enumerate(demos.episode_env_ids) if e == env_id]
    return Demonstrations(
        [demos.episodes[i] for i in keep],
        [demos.max_speeds[i] for i in keep],
        [env_id],
        demos.observation_space,
        demos.action_space,
        [env_id] * len(keep),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=3)
    parser.add_argument("--held-out", type=int, default=6, help="Task 4 demos to recognize")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    add_kwargs_argument(
        parser,
        "--option",
        "a ContextAgent option (JSON, or a word: evidence=events; null: none), repeatable",
        "NAME=VALUE",
    )
    args = parser.parse_args()
    options = dict(args.option)
    rows = []
    for set_index in range(args.sets):
        seeds = [
            (task, tuple(protocol.demonstration_seeds(task, set_index, count)))
            for task, count in protocol.training_demonstrations(protocol.DELIVERY)
        ]
        demos = benchmark.demonstrations(seeds)
        started = time.perf_counter()
        for task in (protocol.LOAD, protocol.CORRIDOR, protocol.UNLOAD):
            fit_contexts(subset(demos, task), **options)
        agent = fit_contexts(demos, **options)
        train_s = time.perf_counter() - started
        held = benchmark.demonstrations(
            [
                (
                    protocol.DELIVERY,
                    tuple(
                        protocol.layout_seeds(
                            protocol.DELIVERY, set_index, args.held_out, kind=args.layouts
                        )
                    ),
                )
            ]
        )
        recognition = recognize_demonstrations(agent, held)
        hindsight = recognize_demonstrations(agent, held, offline=True)
        parts, parts_offline = {}, {}
        for task in (protocol.LOAD, protocol.CORRIDOR, protocol.UNLOAD):
            seeds = protocol.layout_seeds(task, set_index, args.held_out, kind=args.layouts)
            alone = benchmark.demonstrations([(task, tuple(seeds))])
            for labels, offline in ((parts, False), (parts_offline, True)):
                report = recognize_demonstrations(agent, alone, after_s=2.0, offline=offline)
                labels[task.removeprefix("Khepera")] = round(report["accuracy"], 3)
        single = fit_psl(demos)
        observations = np.stack(held.episodes[0].observations)
        contexts_us = act_cost_us(agent, observations, args.repeats)
        single_us = act_cost_us(single, observations, args.repeats)
        row = {
            "set": set_index,
            "train_all_four_s": round(train_s, 2),
            "recognition": round(recognition["accuracy"], 4),
            "per_context": {
                task.removeprefix("Khepera"): round(value["accuracy"], 3)
                for task, value in recognition["per_context"].items()
            },
            "tasks_1_3_after_2s": parts,
            "offline": round(hindsight["accuracy"], 4),
            "offline_per_context": {
                task.removeprefix("Khepera"): round(value["accuracy"], 3)
                for task, value in hindsight["per_context"].items()
            },
            "offline_tasks_1_3_after_2s": parts_offline,
            "upper_segments": agent.training["upper"]["segments"],
            "act_us_contexts": round(contexts_us, 1),
            "act_us_psl": round(single_us, 1),
            "ratio": round(contexts_us / single_us, 2),
        }
        rows.append(row)
        print(json.dumps(row))
    print(
        json.dumps(
            {
                "mean_recognition": round(float(np.mean([r["recognition"] for r in rows])), 4),
                "mean_tasks_1_3_after_2s": round(
                    float(np.mean([v for r in rows for v in r["tasks_1_3_after_2s"].values()])), 4
                ),
                "mean_offline": round(float(np.mean([r["offline"] for r in rows])), 4),
                "mean_offline_tasks_1_3_after_2s": round(
                    float(
                        np.mean([v for r in rows for v in r["offline_tasks_1_3_after_2s"].values()])
                    ),
                    4,
                ),
                "max_train_all_four_s": max(r["train_all_four_s"] for r in rows),
                "mean_act_us_contexts": round(
                    float(np.mean([r["act_us_contexts"] for r in rows])), 1
                ),
                "mean_ratio": round(float(np.mean([r["ratio"] for r in rows])), 2),
            }
        )
    )


if __name__ == "__main__":
    main()
