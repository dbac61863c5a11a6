"""How long ``load_agent`` takes for a Task 4 two-layer agent file, against the context agent's
own reader in the same run (the ratio is the cost of finding out what kind of file it is); and
what keeping the demonstrations costs a Task 4 PSL agent file (version 4), in bytes and in
``PSLAgent.load``'s time, against the same agent saved without them.

    PYTHONPATH=. python3 scripts/bench_loading.py --repeats 3
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from psl_gym.agents.contexts import ContextAgent
from psl_gym.agents.loading import load_agent
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import fit_contexts
from psl_gym.experiments.training import fit_psl


def best_seconds(load, path: Path, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        load(path)
        best = min(best, time.perf_counter() - started)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    (job,) = benchmark.plan([protocol.DELIVERY], ["psl-contexts"], sets=1, rollouts=1)
    agent = fit_contexts(benchmark.demonstrations(job.demonstration_seeds))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "two-layer.json.gz"
        agent.save(path)
        own = best_seconds(ContextAgent.load, path, args.repeats)
        found = best_seconds(load_agent, path, args.repeats)
        size = path.stat().st_size
    print(
        json.dumps(
            {
                "file_bytes": size,
                "context_agent_load_s": round(own, 3),
                "load_agent_s": round(found, 3),
                "ratio": round(found / own, 2),
            }
        )
    )
    psl = fit_psl(benchmark.demonstrations(job.demonstration_seeds))
    row = {"demonstrated_events": sum(len(s) for s in psl.demonstrations)}
    with tempfile.TemporaryDirectory() as folder:
        kept, bare = Path(folder) / "kept.json.gz", Path(folder) / "bare.json.gz"
        psl.save(kept)
        psl.demonstrations = []  # as a file without them (the agent then learns untested)
        psl.save(bare)
        for name, path in (("with_demonstrations", kept), ("without", bare)):
            row[f"{name}_bytes"] = path.stat().st_size
            row[f"{name}_load_s"] = round(best_seconds(PSLAgent.load, path, args.repeats), 3)
    row["bytes_ratio"] = round(row["with_demonstrations_bytes"] / row["without_bytes"], 2)
    row["load_ratio"] = round(row["with_demonstrations_load_s"] / row["without_load_s"], 2)
    print(json.dumps(row))


if __name__ == "__main__":
    main()
