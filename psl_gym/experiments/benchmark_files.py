"""The benchmark's files under ``--out``: results.json, rollouts.csv and benchmark.png.

All are written at the end of a run, each atomically (``psl_gym.fileio``), so an interrupted
or failed run leaves nothing half-written.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from psl_gym.data.episodes import DeferredInterrupts
from psl_gym.experiments.benchmark import JobResult, episodes_of
from psl_gym.experiments.plotting import require_matplotlib
from psl_gym.fileio import write_bytes_atomic


def plot(summary: dict[str, Any], path: Path | None = None) -> bytes:
    """Clean success per task and agent, with its 95 % interval (success as a hollow bar): the
    PNG's bytes, also written to ``path`` if given."""
    figure_class = require_matplotlib()
    rows = summary["results"]
    tasks = list(dict.fromkeys(row["env_id"] for row in rows))
    agents = list(dict.fromkeys(row["agent"] for row in rows))
    figure = figure_class(figsize=(1.8 + 1.6 * len(tasks), 3.6), layout="constrained")
    ax = figure.subplots()
    width = 0.8 / max(len(agents), 1)  # no rows: an interrupted run, an empty figure
    for a, agent in enumerate(agents):
        for t, task in enumerate(tasks):
            row = next((r for r in rows if r["env_id"] == task and r["agent"] == agent), None)
            if row is None:
                continue
            x = t + (a - (len(agents) - 1) / 2) * width
            low, high = row["clean_ci95"]
            rate = row["clean_success_rate"]
            ax.bar(x, row["success_rate"], width, fill=False, edgecolor=f"C{a}")
            ax.bar(x, rate, width, color=f"C{a}", label=agent if t == 0 else None)
            ax.errorbar(x, rate, [[rate - low], [high - rate]], color="black", capsize=3)
    ax.set_xticks(range(len(tasks)), [task.removeprefix("Khepera") for task in tasks])
    ax.set_ylim(0, 1)
    ax.set_ylabel("clean success (hollow: success)")
    if agents:
        ax.legend(fontsize="small")
    protocol = summary["protocol"]
    ax.set_title(
        f"{protocol['layouts']} layouts, {protocol['sets']} sets x "
        f"{protocol['rollouts_per_set']} rollouts{' (partial)' if summary['partial'] else ''}",
        fontsize="medium",
    )
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    png = buffer.getvalue()
    if path is not None:
        write_bytes_atomic(path, png)
    return png


def write_outputs(
    out: str | os.PathLike, summary: dict[str, Any], results: Sequence[JobResult]
) -> None:
    """results.json (the summary), rollouts.csv (one row per rollout) and benchmark.png."""
    folder = Path(out)
    require_matplotlib()  # before any file is written
    rows = episodes_of(results)
    text = io.StringIO()
    if rows:
        writer = csv.DictWriter(text, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    # Every file is made before any is written, and Ctrl-C, SIGTERM or SIGHUP waits until all three
    # are, so neither a failure nor an interrupt leaves a mix of two runs; results.json goes
    # last, so only a kill in the milliseconds between two writes can.
    files = {
        "rollouts.csv": text.getvalue().encode(),
        "benchmark.png": plot(summary),
        "results.json": (json.dumps(summary, indent=1) + "\n").encode(),
    }
    folder.mkdir(parents=True, exist_ok=True)
    with DeferredInterrupts():
        for name, data in files.items():
            write_bytes_atomic(folder / name, data)
