"""Task 4 with an oracle switching the two-layer agent's contexts: what its recognition costs.

The oracle reads the simulator's phase and way points, which no agent has, and makes the context
of that sub-task active (:data:`psl_gym.experiments.recognition.PHASE_SUB_TASKS`); the context's
library then drives as in the two-layer agent. At a switch the new context gets the recent
events as its history (``carried``, as the agent does) or none (``fresh``). The same agent is
also played with its own recognition, and single-library PSL trained on the same
demonstrations (the benchmark's ``psl``). Demonstrations by the scripted teacher or by the
hand-written controllers of ``scripts/event_controller_dev.py``; development layouts only.

    PYTHONPATH=. python3 scripts/contexts_oracle_dev.py --source controller --sets 3 --seed 1
    PYTHONPATH=. python3 scripts/contexts_oracle_dev.py --option switch_cost=20   # a variant
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from event_controller_dev import set_demonstrations, summary

from psl_gym.agents.psl_agent import EnvMemory
from psl_gym.cli.common import add_kwargs_argument
from psl_gym.envs.khepera import normalized_action
from psl_gym.envs.registration import make_env
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import PHASE_SUB_TASKS, fit_contexts
from psl_gym.experiments.training import fit_psl


class OracleSwitch:
    """The context agent's libraries, switched by the simulator's phases (one env)."""

    def __init__(self, agent, env, carried: bool) -> None:
        self.agent, self.env, self.carried = agent, env, carried
        self.tasks = [context.env_ids[0] for context in agent.agents]
        self.mapping = PHASE_SUB_TASKS[protocol.DELIVERY]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        world = self.env.unwrapped
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.active, self.memory, self.events = None, EnvMemory(), ()
        phase = (world.phase, world.next_waypoint)
        index = self.tasks.index(self.mapping.get(phase, self.mapping.get(world.phase)))
        library = self.agent.agents[index]
        if index != self.active:
            history = self.events[-library._history_cap :] if self.carried else ()
            self.memory = EnvMemory(history, self.memory.last_action, 0, self.memory.levels)
            self.active = index
        action, self.memory = library.act(self.memory, np.asarray(observation).reshape(-1))
        self.events = (*self.events, self.memory.levels, action)[-1000:]
        return normalized_action(action, self.agent.max_speed), state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", choices=("teacher", "controller"), default="teacher")
    parser.add_argument("--sets", type=int, default=3)
    parser.add_argument("--layouts", type=int, default=20, help="per set")
    parser.add_argument("--seed", type=int, default=0, help="run seed: other sets and layouts")
    add_kwargs_argument(parser, "--option", "a fit_contexts option (JSON)", "NAME=VALUE")
    args = parser.parse_args()
    outcomes: dict[str, list] = {
        "oracle, fresh": [],
        "oracle, carried": [],
        "recognition": [],
        "psl, one library": [],
    }
    for set_index in range(args.sets):
        demos = set_demonstrations(protocol.DELIVERY, set_index, args.seed, args.source)
        agent = fit_contexts(demos, **dict(args.option))
        layouts = protocol.layout_seeds(
            protocol.DELIVERY, set_index, args.layouts, args.seed, kind="development"
        )
        env = make_env(protocol.DELIVERY, max_speed=agent.max_speed)
        try:
            players = {
                "oracle, fresh": OracleSwitch(agent, env, carried=False),
                "oracle, carried": OracleSwitch(agent, env, carried=True),
                "recognition": agent,
                "psl, one library": fit_psl(demos),
            }
            for name, player in players.items():
                outcomes[name] += [benchmark.play(env, player, seed) for seed in layouts]
        finally:
            env.close()
    for name, played in outcomes.items():
        print(json.dumps({"source": args.source, "switching": name, **summary(played)}))


if __name__ == "__main__":
    main()
