"""Where the two-layer agent goes wrong in Task 4: its contexts against the simulator's phases.

``segments``: each set's composite (Task 4) demonstration as :meth:`ContextAgent.segment` labels
it, run by run against the sub-tasks of its phases (``PHASE_SUB_TASKS``), and the share of
stages that agree; "Load first" counts the sets whose upper layer begins with the Load context.
``rollouts``: the agent's Task 4 rollouts on development layouts, each as the runs of (active
context, phase) it went through. Demonstrations by the scripted teacher or by the hand-written
controllers of ``scripts/event_controller_dev.py``. The phases only score; nothing here acts
on them. Development seeds only.

    PYTHONPATH=.:scripts python3 scripts/contexts_trace_dev.py segments --source teacher \\
        --sets 6 --seed 1
    PYTHONPATH=.:scripts python3 scripts/contexts_trace_dev.py rollouts --source controller \\
        --sets 3 --layouts 20 --seed 1 --option lengths='"total"' --option fraction=1.0
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from event_controller_dev import set_demonstrations

import psl_gym.agents.contexts as contexts
from psl_gym.agents.psl_agent import demonstration_events
from psl_gym.cli.common import add_kwargs_argument
from psl_gym.envs.registration import make_env
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import (
    PHASE_SUB_TASKS,
    fit_contexts,
    split_demonstrations,
    stage_sub_tasks,
)


def short(env_id: str | None) -> str:
    return (env_id or "?").removeprefix("Khepera").removesuffix("-v0")


def runs(pairs: list[tuple[str, str]]) -> str:
    """``a/b:n`` for each run of equal pairs."""
    merged: list[list[Any]] = []
    for pair in pairs:
        if merged and merged[-1][0] == pair:
            merged[-1][1] += 1
        else:
            merged.append([pair, 1])
    return " ".join(f"{a}/{b}:{n}" for (a, b), n in merged)


class PhaseTrace:
    """The agent, recording its active context and the simulator's sub-task per stage."""

    def __init__(self, agent: Any, env: Any) -> None:
        self.agent, self.env, self.stages = agent, env, []
        self.mapping = PHASE_SUB_TASKS[protocol.DELIVERY]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        world = self.env.unwrapped
        action, state = self.agent.predict(observation, state, episode_start, deterministic)
        truth = self.mapping.get((world.phase, world.next_waypoint), self.mapping.get(world.phase))
        self.stages.append((short(self.agent.contexts[state[0].active]), world.phase, truth))
        return action, state

    def __getattr__(self, name: str) -> Any:  # no_match_count, ... of the agent
        return getattr(self.agent, name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("segments", "rollouts"))
    parser.add_argument("--source", choices=("teacher", "controller"), default="teacher")
    parser.add_argument("--sets", type=int, default=3)
    parser.add_argument("--layouts", type=int, default=20, help="rollouts: per set")
    parser.add_argument("--seed", type=int, default=0, help="run seed: other sets and layouts")
    add_kwargs_argument(parser, "--option", "a ContextAgent setting (JSON)", "NAME=VALUE")
    parser.add_argument(
        "--segment-evidence",
        choices=contexts.EVIDENCE,
        help="what segmenting a demonstration scores (default: SEGMENT_EVIDENCE)",
    )
    args = parser.parse_args()
    options = dict(args.option)
    if args.segment_evidence:  # read by ContextAgent.segment at each call
        contexts.SEGMENT_EVIDENCE = args.segment_evidence
    switch_cost = options.get("switch_cost", contexts.DEFAULT_SWITCH_COST)
    agreed, load_first, outcomes = [], 0, []
    for set_index in range(args.sets):
        demos = set_demonstrations(protocol.DELIVERY, set_index, args.seed, args.source)
        agent = fit_contexts(demos, **options)
        segments = agent.training["upper"]["segments"]
        load_first += bool(segments) and segments[0][0] == protocol.LOAD
        if args.mode == "segments":
            events = demonstration_events(demos, agent.encoder)
            for index in split_demonstrations(demos)[1]:
                labels = [
                    agent.contexts[label]
                    for label in agent.segment(events[index], switch_cost=switch_cost)
                ]
                truth = stage_sub_tasks(protocol.DELIVERY, demos.episodes[index].infos)
                truth = truth[: len(labels)]
                agreed.append(float(np.mean([a == b for a, b in zip(labels, truth, strict=False)])))
                pairs = [(short(a), short(b)) for a, b in zip(labels, truth, strict=False)]
                print(set_index, f"agree={agreed[-1]:.3f}", runs(pairs))
            continue
        env = make_env(protocol.DELIVERY, max_speed=agent.max_speed)
        try:
            layouts = protocol.layout_seeds(
                protocol.DELIVERY, set_index, args.layouts, args.seed, kind="development"
            )
            for seed in layouts:
                trace = PhaseTrace(agent, env)
                outcome = benchmark.play(env, trace, seed)
                outcomes.append(outcome)
                agree = np.mean([short(t) == c for c, _, t in trace.stages])
                mark = "clean" if outcome.clean_success else "success" if outcome.success else "-"
                pairs = [(c, p) for c, p, _ in trace.stages]
                print(set_index, seed, mark, f"agree={agree:.2f}", runs(pairs))
        finally:
            env.close()
    summary: dict[str, Any] = {"mode": args.mode, "source": args.source, "options": options}
    summary["load_first"] = f"{load_first} of {args.sets}"
    if agreed:
        summary["agree"] = round(float(np.mean(agreed)), 3)
    if outcomes:
        summary["success"] = round(float(np.mean([o.success for o in outcomes])), 3)
        summary["clean"] = round(float(np.mean([o.clean_success for o in outcomes])), 3)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
