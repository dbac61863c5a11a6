"""Online recognition rules against the agent's own (development layouts; ``--layouts test``
only for final figures).

For each demonstration set, the Task 4 agent (Tasks 1-3 as contexts, the upper layer from
Task 4's demonstration) labels held-out teacher demonstrations of every task, and each rule is
scored against the phases (Tasks 1-3 after their first 2 s), as ``contexts_dev.py`` does:

- ``agent``: the agent's switching rule (``ContextAgent.recognize``), as it drives;
- ``opening-F``: the same, but while the first context of an episode is active any context
  takes over with F times the threshold rather than ``surprise`` times (the upper layer's
  first context is a guess for a demonstration of one sub-task alone);
- ``causal-E-C``: no upper layer, each stage labelled with the last context of the best
  segmentation of the stages so far (the offline Viterbi's forward pass, switch cost C,
  evidence E: observations, or the teacher's actions too);
- ``offline``: with hindsight (``ContextAgent.segment``).

    PYTHONPATH=. python3 scripts/recognition_rules_dev.py --sets 4 --held-out 4
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from psl_gym.agents.contexts import ContextAgent
from psl_gym.agents.psl_agent import demonstration_events
from psl_gym.data.datasets import Demonstrations
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import fit_contexts, stage_sub_tasks

SKIP_STAGES = round(2.0 / STAGE_DURATION_S)  # Tasks 1-3 are scored after their first 2 s


def causal(agent: ContextAgent, sequence: Sequence, evidence: str, switch_cost: float) -> list:
    """The forward pass of ``ContextAgent.segment``: each stage's best last context."""
    loss = 1.0 - agent.stage_scores(sequence, evidence)
    if not len(loss):
        return [agent.start] * ((len(sequence) + 1) // 2)
    cost = loss[0].copy()
    labels = [int(np.argmin(cost))]
    for stage_loss in loss[1:]:
        cost = np.minimum(cost, cost.min() + switch_cost) + stage_loss
        labels.append(int(np.argmin(cost)))
    return [labels[0], *labels]  # stage 0 (the reset observation) as stage 1


def opening(agent: ContextAgent, factor: float) -> Callable[[Sequence], list]:
    """``agent.recognize`` with ``surprise`` = ``factor`` while the first context is active."""
    step = agent.step

    def opened(memory: Any, observation: Any) -> Any:
        if len(memory.upper) > 2:  # (start marker, first context): still the first
            return step(memory, observation)
        surprise, agent.surprise = agent.surprise, factor
        try:
            return step(memory, observation)
        finally:
            agent.surprise = surprise

    def recognize(sequence: Sequence) -> list:
        agent.step = opened
        try:
            return agent.recognize(sequence)
        finally:
            del agent.step

    return recognize


def accuracy(agent: ContextAgent, demos: Demonstrations, label: Callable, skip: int) -> float:
    """The share of scored stages whose label is the phases' sub-task (NaN: none scored)."""
    tasks = [context.env_ids[0] for context in agent.agents]
    right = total = 0
    sequences = demonstration_events(demos, agent.encoder)
    for episode, sequence, env_id in zip(
        demos.episodes, sequences, demos.episode_env_ids, strict=True
    ):
        labels = label(sequence)
        truth = stage_sub_tasks(env_id, episode.infos)[: len(labels)]
        for got, task in zip(labels[skip:], truth[skip:], strict=False):
            if task is not None:
                right, total = right + (tasks[got] == task), total + 1
    return right / total if total else float("nan")


def main() -> None:
    """One JSON line per set and task, then one per rule (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=4)
    parser.add_argument("--held-out", type=int, default=4, help="demonstrations per task")
    parser.add_argument("--layouts", choices=("development", "test"), default="development")
    args = parser.parse_args()
    if args.sets < 1 or args.held_out < 1:
        parser.error("--sets and --held-out must be at least 1")
    scores: dict[tuple[str, str], list[float]] = {}
    for set_index in range(args.sets):
        seeds = [
            (task, tuple(protocol.demonstration_seeds(task, set_index, count)))
            for task, count in protocol.training_demonstrations(protocol.DELIVERY)
        ]
        agent = fit_contexts(benchmark.demonstrations(seeds))
        rules: dict[str, Callable] = {"agent": agent.recognize}
        rules |= {f"opening-{f:g}": opening(agent, f) for f in (1.5, 1.0, 0.5)}
        for evidence in ("observations", "events"):
            for cost in (5.0, 10.0, 20.0):
                rules[f"causal-{evidence}-{cost:g}"] = lambda s, a=agent, e=evidence, c=cost: (
                    causal(a, s, e, c)
                )
        rules["offline"] = agent.segment
        for task in (*protocol.TASKS[:3], protocol.DELIVERY):
            layouts = protocol.layout_seeds(task, set_index, args.held_out, kind=args.layouts)
            held = benchmark.demonstrations([(task, tuple(layouts))])
            skip = 0 if task == protocol.DELIVERY else SKIP_STAGES
            row = {name: accuracy(agent, held, rule, skip) for name, rule in rules.items()}
            for name, value in row.items():
                scores.setdefault((task, name), []).append(value)
            print(json.dumps({"set": set_index, "task": task, **row}))
    for name in rules:
        parts = [float(np.mean(scores[(task, name)])) for task in protocol.TASKS[:3]]
        print(
            json.dumps(
                {
                    "rule": name,
                    "task_4": round(float(np.mean(scores[(protocol.DELIVERY, name)])), 3),
                    "tasks_1_3_after_2s": round(float(np.mean(parts)), 3),
                    "per_task": [round(part, 3) for part in parts],
                }
            )
        )


if __name__ == "__main__":
    main()
