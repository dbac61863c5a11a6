"""How long ``load_agent`` takes for a Task 4 two-layer agent file, against the context agent's
own reader in the same run (the ratio is the cost of finding out what kind of file it is).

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
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.recognition import fit_contexts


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


if __name__ == "__main__":
    main()
