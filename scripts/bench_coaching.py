"""The cost of learning a takeover on line (``PSLAgent.learn_stages``) per learned event,
against ``PSL.learn`` of the same events after the same history in the same run (issue 14: it
must stay that of ``learn``), for agents trained on Task 1's and Task 4's paper-scale
demonstrations (set 0).

The takeovers are stretches of ``--held-out`` teacher demonstrations (development layouts), 2 s
each, every 3 s, learned after the events before them. Each repeat learns them into a fresh copy
of the trained agent, the learners taking turns: ``PSL.learn``, ``learn_stages`` untested (as an
agent without demonstrations) and ``learn_stages`` as the agent learns, every correction tested
against its demonstrations. The table behind the test is built once beforehand and timed apart
(``table_s``), as the agent builds it at its first takeover.

    PYTHONPATH=. python3 scripts/bench_coaching.py --repeats 3
"""

from __future__ import annotations

import argparse
import copy
import json
import time

from psl_gym.agents.encoding import started
from psl_gym.agents.psl_agent import PSLAgent, demonstration_events
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.training import fit_psl
from psl_gym.learners.evidence import Occurrences

TAKEOVER_EVENTS = 40  # 2 s: 20 stages of an observation and an action
EVERY_EVENTS = 60  # a takeover every 3 s


def takeovers(sequences: list[list]) -> list[tuple[list, list]]:
    """(history, taught events) pairs cut from held-out demonstrations."""
    cut = []
    for sequence in sequences:
        for start in range(EVERY_EVENTS, len(sequence) - TAKEOVER_EVENTS, EVERY_EVENTS):
            start -= start % 2  # the history ends with an observation, as in coaching
            cut.append((sequence[: start + 1], sequence[start + 1 : start + 1 + TAKEOVER_EVENTS]))
    return cut


def best_us_per_event(learners: dict, agent, cut, repeats: int) -> dict[str, float]:
    """Per learner, microseconds per taught event, best of ``repeats``; the learners take
    turns within each repeat, each on a fresh copy of ``agent``, so the machine's drift hits
    them alike."""
    events = sum(len(taught) for _, taught in cut)
    best = dict.fromkeys(learners, float("inf"))
    for _ in range(repeats):
        for name, learn in learners.items():
            fresh = copy.deepcopy(agent)
            started = time.perf_counter()
            for history, taught in cut:
                learn(fresh, history, taught)
            best[name] = min(best[name], (time.perf_counter() - started) / events * 1e6)
    return best


def library_learn(agent, history, taught) -> None:
    """The baseline: ``PSL.learn`` alone, after the same history, as ``learn_stages`` calls it."""
    context = started(history)[-agent._history_cap :]
    specific = agent.library.confidence_update == "authors"
    agent.library.learn([*context, *taught], start=len(context), specific=specific)


def untested_learn_stages(agent, history, taught) -> None:
    """``learn_stages`` of an agent without demonstrations: every correction untested."""
    demonstrations, agent.demonstrations = agent.demonstrations, []
    try:
        agent.learn_stages(history, taught)
    finally:
        agent.demonstrations = demonstrations


def trained(task: str, held_out: int) -> tuple:
    """Set 0's agent for ``task``, the takeovers cut from its held-out demonstrations, and the
    seconds its training took."""
    seeds = [
        (name, tuple(protocol.demonstration_seeds(name, 0, count)))
        for name, count in protocol.training_demonstrations(task)
    ]
    demonstrations = benchmark.demonstrations(seeds)
    started = time.perf_counter()
    agent = fit_psl(demonstrations)
    training_s = time.perf_counter() - started
    held = benchmark.demonstrations(
        [(task, tuple(protocol.layout_seeds(task, 0, held_out, kind="development")))]
    )
    return agent, takeovers(demonstration_events(held, agent.encoder)), training_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--held-out", type=int, default=10, help="development demonstrations cut into takeovers"
    )
    args = parser.parse_args()
    rows = []
    for task in (protocol.LOAD, protocol.DELIVERY):
        agent, cut, training_s = trained(task, args.held_out)
        row = {"task": task, "training_s": training_s}
        started = time.perf_counter()
        agent._occurrences = Occurrences(agent.library, agent.demonstrations)  # as at a takeover
        row |= {"table_s": time.perf_counter() - started, "places": len(agent._occurrences)}
        row |= {"library": len(agent.library), "takeovers": len(cut)}
        learners = {
            "learn_us": library_learn,
            "untested_us": untested_learn_stages,
            "learn_stages_us": PSLAgent.learn_stages,
        }
        row |= best_us_per_event(learners, agent, cut, args.repeats)
        row["untested_ratio"] = row["untested_us"] / row["learn_us"]
        row["ratio"] = row["learn_stages_us"] / row["learn_us"]
        rows.append(row)
    for row in rows:
        print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()}))


if __name__ == "__main__":
    main()
