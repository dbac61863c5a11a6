"""Behaviour recognition: training the two-layer context agent, and scoring what it recognizes
against the simulator's phases.

Contexts come from how the demonstrations were recorded: each dataset (``psl-gym train``) or
each task's demonstrations (the benchmark) is one behaviour. A composite task's
demonstrations (:data:`COMPOSITE_TASKS`: Task 4) teach the upper layer instead, unlabelled.
The simulator's phases serve only to score recognition; :data:`PHASE_SUB_TASKS` is the one
place that says which sub-task each phase of each task belongs to.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from functools import cache
from typing import Any

from psl_gym.agents.contexts import ContextAgent
from psl_gym.agents.encoding import Event, EventEncoder
from psl_gym.agents.psl_agent import DEFAULT_FALLBACK, demonstration_events
from psl_gym.data.datasets import Demonstrations, load_demonstrations
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.envs.registration import make_env
from psl_gym.errors import InputError
from psl_gym.experiments.protocol import CORRIDOR, DELIVERY, LOAD, UNLOAD
from psl_gym.experiments.training import PSL_OPTIONS, check_psl_options

# A composite task -> the behaviours it is made of (the paper's Task 4: Tasks 1-3).
COMPOSITE_TASKS: dict[str, tuple[str, ...]] = {DELIVERY: (LOAD, CORRIDOR, UNLOAD)}

# Task -> phase (or (phase, way points passed in it)) -> the sub-task it belongs to. Task 4's
# "deliver" phase spans three behaviours: the turn after loading and the drive back down
# corridor A (Task 1's turn and return), corridors A-B-C (Task 2), the approach to the unload
# corner once past it (Task 3).
PHASE_SUB_TASKS: dict[str, dict[Any, str]] = {
    LOAD: {p: LOAD for p in ("approach", "loading", "turn", "return", "done", "failed")},
    CORRIDOR: {p: CORRIDOR for p in ("drive", "done")},
    UNLOAD: {
        p: UNLOAD
        for p in ("approach", "unloading", "push", "back_away", "turn_away", "done", "failed")
    },
    DELIVERY: {
        "approach_load": LOAD,
        "loading": LOAD,
        ("deliver", 0): LOAD,
        ("deliver", 1): CORRIDOR,
        ("deliver", 2): CORRIDOR,
        ("deliver", 3): UNLOAD,
        "unloading": UNLOAD,
        "push": UNLOAD,
        "back_away": UNLOAD,
        "done": UNLOAD,
    },
}


# ------------------------------------------------------------------ training


def split_demonstrations(demos: Demonstrations) -> tuple[dict[str, list[int]], list[int]]:
    """Episode indices per context (an env id each) and those of composite demonstrations
    (a composite task whose behaviours are all among the others)."""
    env_ids = demos.episode_env_ids or [demos.env_ids[0] if demos.env_ids else ""] * len(
        demos.episodes
    )
    if len(env_ids) != len(demos.episodes):
        raise ValueError(f"{len(env_ids)} episode env ids for {len(demos.episodes)} episodes")
    groups: dict[str, list[int]] = {}
    for index, env_id in enumerate(env_ids):
        groups.setdefault(env_id, []).append(index)
    composite: list[int] = []
    for env_id, parts in COMPOSITE_TASKS.items():
        if env_id in groups and all(part in groups for part in parts):
            composite += groups.pop(env_id)
    return groups, composite


def fit_contexts(
    demos: Demonstrations,
    *,
    encoder: EventEncoder | None = None,
    fallback: str = DEFAULT_FALLBACK,
    **options: Any,
) -> ContextAgent:
    """A context agent for ``demos``: one context per env id of its episodes, a composite
    task's episodes (when its behaviours are there too) for the upper layer."""
    encoder = encoder or EventEncoder()
    events = demonstration_events(demos, encoder)
    groups, composite = split_demonstrations(demos)
    return _fit(
        {name: [events[i] for i in indices] for name, indices in groups.items()},
        {name: name for name in groups},
        [events[i] for i in composite],
        demos,
        encoder,
        fallback,
        options,
    )


def train_contexts(
    dataset_ids: Sequence[str],
    composite_ids: Sequence[str] = (),
    out: str | os.PathLike | None = None,
    *,
    encoder: EventEncoder | None = None,
    fallback: str = DEFAULT_FALLBACK,
    **options: Any,
) -> ContextAgent:
    """Each dataset a context (named by its id), the composite datasets for the upper layer;
    saved to ``out`` if given."""
    if not dataset_ids:
        raise InputError("a context agent needs at least one (non-composite) dataset")
    named = [*dataset_ids, *composite_ids]
    if len(set(named)) != len(named):
        raise InputError("a dataset is named twice: its episodes would count twice")
    check_psl_options(
        fallback=fallback,
        **{k: v for k, v in options.items() if k in PSL_OPTIONS},
    )
    encoder = encoder or EventEncoder()
    contexts: dict[str, list[list[Event]]] = {}
    context_envs: dict[str, str] = {}
    everything: list[Demonstrations] = []
    for dataset_id in dataset_ids:
        demos = load_demonstrations([dataset_id])
        contexts[dataset_id] = demonstration_events(demos, encoder)
        context_envs[dataset_id] = demos.env_ids[0] if demos.env_ids else ""
        everything.append(demos)
    composites: list[list[Event]] = []
    if composite_ids:
        demos = load_demonstrations(list(composite_ids))
        composites = demonstration_events(demos, encoder)
        everything.append(demos)
    merged = Demonstrations(
        [e for d in everything for e in d.episodes],
        [s for d in everything for s in d.max_speeds],
        list(dict.fromkeys(env for d in everything for env in d.env_ids)),
        everything[0].observation_space,
        everything[0].action_space,
    )
    agent = _fit(contexts, context_envs, composites, merged, encoder, fallback, options)
    agent.training["datasets"] = list(dataset_ids)
    agent.training["composite_datasets"] = list(composite_ids)
    if out is not None:
        agent.save(out)
    return agent


def _fit(
    contexts: dict[str, list[list[Event]]],
    context_envs: dict[str, str],
    composites: list[list[Event]],
    demos: Demonstrations,
    encoder: EventEncoder,
    fallback: str,
    options: dict[str, Any],
) -> ContextAgent:
    agent = ContextAgent.fit(
        contexts,
        composites,
        fallback=fallback,
        encoder=encoder,
        max_speed=demos.max_speed,
        env_ids=demos.env_ids,
        observation_space=demos.observation_space,
        action_space=demos.action_space,
        **options,
    )
    for name, context in zip(agent.contexts, agent.agents, strict=True):
        context.env_ids = [context_envs[name]] if context_envs[name] else []
        context.max_speed = agent.max_speed
    return agent


# ------------------------------------------------------------------ scoring


@cache
def _phases(env_id: str) -> tuple[str, ...]:
    env = make_env(env_id)
    try:
        return tuple(env.unwrapped.PHASES)
    finally:
        env.close()


def _column(infos: Any, key: str) -> list:
    """One info key per stage, from a Minari episode's dict of arrays or a list of dicts."""
    if isinstance(infos, dict):
        value = infos.get(key)
        return [] if value is None else list(value)
    return [info.get(key) for info in infos]


def stage_sub_tasks(env_id: str, infos: Any) -> list[str | None]:
    """The sub-task of every stage by the simulator's phases (None where unknown)."""
    mapping = PHASE_SUB_TASKS.get(env_id)
    phases = [str(p.decode() if isinstance(p, bytes) else p) for p in _column(infos, "phase")]
    if mapping is None or not phases:
        return [None] * len(phases)
    terms = infos.get("reward_terms") if isinstance(infos, dict) else None
    progress = (
        list(terms["progress"])
        if isinstance(terms, dict) and "progress" in terms
        else [(info.get("reward_terms") or {}).get("progress", 0) for info in infos]
        if not isinstance(infos, dict)
        else [0] * len(phases)
    )
    order = _phases(env_id) if any(isinstance(key, tuple) for key in mapping) else ()
    best, passed, labels = -1, 0, []
    for phase, gain in zip(phases, progress, strict=False):
        index = order.index(phase) if phase in order else best
        phase_gain = max(0, index - best) if best >= 0 else 0
        best = max(best, index)
        waypoint = int(round(float(gain))) - phase_gain
        if phase == "deliver" and waypoint > 0:
            passed += waypoint
        labels.append(mapping.get((phase, passed), mapping.get(phase)))
    return labels


def recognize_demonstrations(
    agent: ContextAgent, demos: Demonstrations, *, after_s: float = 0.0, offline: bool = False
) -> dict[str, Any]:
    """Every stage of every episode labelled with the recognized context, and where the
    episodes carry phases, scored against them: ``{"accuracy", "stages", "per_context",
    "episodes"}`` (``per_context``: per sub-task by the phases, its stages and the share
    recognized as it). The first ``after_s`` seconds of each episode are labelled but not
    scored (recognition needs a few stages of evidence).

    Online (the default), each stage is labelled as the agent would while driving, from the
    stages before it (:meth:`ContextAgent.recognize`). ``offline`` labels a recorded episode
    with hindsight: the segmentation that teaches the upper layer (:meth:`ContextAgent.segment`,
    the whole episode, the demonstrator's actions as evidence too, no upper layer)."""
    if not 0 <= after_s < math.inf:
        raise ValueError(f"after_s must be a finite number of seconds >= 0, got {after_s}")
    skip = round(after_s / STAGE_DURATION_S)
    sequences = demonstration_events(demos, agent.encoder)
    env_ids = demos.episode_env_ids or [demos.env_ids[0] if demos.env_ids else ""] * len(sequences)
    context_tasks = [
        context.env_ids[0] if context.env_ids else name
        for name, context in zip(agent.contexts, agent.agents, strict=True)
    ]
    right = total = 0
    per: dict[str, list[int]] = {}
    episodes = []
    for episode, sequence, env_id in zip(demos.episodes, sequences, env_ids, strict=True):
        labels = agent.segment(sequence) if offline else agent.recognize(sequence)
        truth = stage_sub_tasks(env_id, episode.infos)[: len(labels)]
        names = [agent.contexts[label] for label in labels]
        for label, task in zip(labels[skip:], truth[skip:], strict=False):
            if task is None:
                continue
            hit = context_tasks[label] == task
            right, total = right + hit, total + 1
            counts = per.setdefault(task, [0, 0])
            counts[0] += hit
            counts[1] += 1
        episodes.append({"env_id": env_id, "contexts": names, "sub_tasks": truth})
    return {
        "accuracy": right / total if total else None,
        "stages": total,
        "per_context": {
            task: {"stages": n, "accuracy": hits / n} for task, (hits, n) in per.items()
        },
        "episodes": episodes,
    }
