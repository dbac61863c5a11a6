"""Reproduce the paper on the simulator, under the benchmark protocol: demonstrations, PSL,
Table 1, Fig. 3, success over demonstration sets and against demonstrations.

``psl-gym reproduce --out results`` runs the paper's experiments end to end and writes
``results/report.md`` with its tables and figures:

1. the scripted teacher records demonstration set 0 of every task, the paper's minutes of
   demonstration (docs/tasks.md), as Minari datasets under ``results/datasets``
   (``MINARI_DATASETS_PATH`` points there while it runs, so nothing outside ``results`` is
   touched);
2. the benchmark protocol (docs/benchmark.md) on every task: PSL with each fallback, the teacher
   and, where Stable-Baselines3 is installed, behaviour cloning, each trained per independent
   demonstration set and played on that set's test layouts, pooled with 95 % intervals
   (``benchmark.png``, ``benchmark.json``);
3. Table 1 beside the paper's figures: PSL on set 0 (``table1.csv``, ``*.agent.json.gz``);
4. Fig. 3: PSL, S-Learning and a first-order Markov model on Case 1 (the Task 1
   demonstrations), Case 2 (the Task 4 demonstration) and Case 3 (the sine)
   (``comparison.csv``, ``comparison.png``);
5. PSL's success against the number of demonstrations for Tasks 1-3, with intervals
   (``demonstrations.png``);
6. the two-layer agent (one library per sub-task, an upper PSL over them) on set 0: which
   sub-task it recognizes in held-out teacher demonstrations (``delivery-contexts.agent.json.gz``);
7. a demonstration beside a repetition for every task (``trajectory-*.png``), and Task 4 by
   the two-layer agent coloured by context (``trajectory-delivery-contexts.png``);
8. coaching against demonstrations: clean success against teacher time for demonstrations
   only and for 3 demonstrations followed by robot-gated or teacher-gated coaching, per task
   (:mod:`psl_gym.experiments.coaching_study`; ``coaching.png``, ``coaching.json``).

Every figure comes from test layouts, which nothing was tuned on; the work runs on every core.
``--quick`` is a much smaller run for tests and a first look. PPO, which learns from the
reward alone and takes minutes a task, is in ``psl-gym baselines``.
"""

from __future__ import annotations

import contextlib
import os
import platform
import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path

from psl_gym.experiments import protocol
from psl_gym.experiments.protocol import PAPER_SCALE, TASK_LABELS, TASKS, Scale
from psl_gym.experiments.reproduce_sections import (
    Run,
    TrainingOptions,
    benchmark_section,
    coaching_section,
    demonstration_curve,
    failures,
    fig3,
    log,
    recognition,
    record_demonstrations,
    table1,
    train_set0_agents,
    trajectories,
)
from psl_gym.fileio import write_text_atomic


@contextlib.contextmanager
def datasets_in(path: Path) -> Iterator[None]:
    """Point ``MINARI_DATASETS_PATH`` at ``path`` for the duration (Minari reads it per call)."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    path.mkdir(parents=True, exist_ok=True)
    os.environ["MINARI_DATASETS_PATH"] = str(path.resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


# ------------------------------------------------------------------ the whole run


def reproduce(
    out_dir: str | os.PathLike,
    *,
    scale: Scale = PAPER_SCALE,
    options: TrainingOptions | None = None,
    seed: int = 0,
    progress: bool = True,
    workers: int | None = None,
) -> Run:
    """Run every experiment into ``out_dir`` and write ``report.md``; returns the run."""
    run = Run(Path(out_dir), scale, options or TrainingOptions(), seed, workers)
    protocol.check_run_seed(seed)
    run.out_dir.mkdir(parents=True, exist_ok=True)
    mark_unfinished(run.out_dir)
    steps: list[tuple[str, str, Callable[[], str]]] = [
        ("demonstrations", "Demonstrations (set 0)", lambda: record_demonstrations(run, progress)),
        (
            "benchmark",
            "The benchmark: every agent, every set",
            lambda: benchmark_section(run, progress),
        ),
        ("table1", "Table 1", lambda: table1(run)),
        ("failures", "Where PSL's failed rollouts ended", lambda: failures(run)),
        ("fig3", "Fig. 3: PSL, S-Learning and 1MM", lambda: fig3(run)),
        ("curve", "Success against demonstrations", lambda: demonstration_curve(run, progress)),
        ("agents", "The agents of set 0", lambda: train_set0_agents(run)),
        ("recognition", "Recognition", lambda: recognition(run)),
        ("trajectories", "Demonstration and repetition", lambda: trajectories(run)),
        ("coaching", "Coaching against demonstrations", lambda: coaching_section(run)),
    ]
    started = time.perf_counter()
    with datasets_in(run.out_dir / "datasets"):
        for number, (key, title, experiment) in enumerate(steps, start=1):
            log(f"[{number}/{len(steps)}] {title} ...")
            began = time.perf_counter()
            run.sections[key] = experiment()
            run.timings[key] = time.perf_counter() - began
            log(f"[{number}/{len(steps)}] {title}: {run.timings[key]:.1f} s")
    run.timings["total"] = time.perf_counter() - started
    write_report(run, [(key, title) for key, title, _ in steps])
    return run


def mark_unfinished(out_dir: Path) -> None:
    """Replace an earlier run's ``report.md`` with a note that this run has not finished: each
    section replaces its own files as it ends, so an interrupted run leaves files of two runs,
    which the old report would describe as its own."""
    path = out_dir / "report.md"
    if path.exists():
        when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        write_text_atomic(
            path,
            f"# psl-gym reproduce: unfinished\n\nA run into this folder began at {when} and "
            "has not finished (it was interrupted, or it is still running). The files here may "
            "come from it and from an earlier run; this report is written when a run ends.\n",
        )


def write_report(run: Run, sections: list[tuple[str, str]]) -> Path:
    """``report.md``: the tables and figures with the settings and timings of the run."""
    options, scale = run.options, run.scale
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    demos = ", ".join(f"{scale.demonstrations[env_id]} ({TASK_LABELS[env_id]})" for env_id in TASKS)
    texts = {
        "benchmark": "![benchmark](benchmark.png)\n\n"
        f"{scale.demonstration_sets} independent demonstration sets per task ({demos} teacher "
        f"demonstrations each; Task 4 learns from Tasks 1-3's and its own), each agent trained "
        f"per set and played on {scale.rollouts} test layouts of the set. Clean success: success "
        "with no stage in wall contact. Stuck: the paper's 'needed help' (10 s without moving). "
        "`psl` is PSL with the `nearest` fallback; `psl-repeat` and `psl-stop` the paper's "
        "robot (it kept going or waited for help); `psl-contexts` the two-layer agent (Task 4 "
        "only; on Tasks 1-3 it is `psl`), `psl-contexts-repeat` the same with the `repeat` "
        "fallback. "
        "All rows: `benchmark.json`.",
        "fig3": "![Fig. 3](comparison.png)\n\nPer-event curves: `comparison.csv`.",
        "curve": "![success against demonstrations](demonstrations.png)\n\nEach point: PSL "
        f"trained on the first N demonstrations of {scale.curve_sets} independent sets, "
        f"{scale.curve_rollouts} test layouts per set.",
        "recognition": "The two-layer agent of set 0 (`delivery-contexts.agent.json.gz`: "
        "Tasks 1-3's datasets its contexts, Task 4's its upper layer, unlabelled) labels every "
        "stage of teacher demonstrations recorded on set 0's test layouts, online as it acts "
        "and offline, with hindsight (`psl-gym recognize --offline`: the whole episode "
        "segmented at once); a stage counts where the label is the sub-task the simulator's "
        "phase belongs to. "
        "Tasks 1-3 from their first 2 s on.",
        "coaching": "![coaching against demonstrations](coaching.png)\n\nEach point pooled "
        f"over {scale.coaching_runs} independent runs (demonstration sets), "
        f"{scale.coaching_rollouts} test layouts per run, every agent played with nobody to "
        "help. Teacher time: the demonstrations and the takeovers; watched: every stage the "
        "teacher-gated teacher watched (robot-gated: the stages it drove). Coaching episodes "
        "are on demonstration seeds, never on test or development layouts. All points and "
        "the comparisons: `coaching.json`.",
        "table1": "In brackets: the paper's Table 1. PSL trained on demonstration set 0, "
        f"played on its {scale.rollouts} test layouts (the benchmark's set 0). Rows: "
        "`table1.csv`.",
    }
    lines = [
        "# psl-gym reproduction of Billing et al., Predictive Learning from Demonstration",
        "",
        f"Run {when} on {machine}; total {run.timings['total']:.0f} s; run seed {run.seed} "
        "(every figure on test layouts: docs/benchmark.md).",
        f"PSL trained until a pass predicted {100 * options.target_accuracy:.0f} % of the "
        f"demonstrated {options.criterion} (at most {options.max_passes} passes); fallback "
        f"where no hypothesis matches: `{options.fallback}`; IR encoder hysteresis "
        f"{options.hysteresis:g}.",
    ]
    for key, title in sections:
        lines += ["", f"## {title}", "", run.sections[key]]
        if key in texts:
            lines += ["", texts[key]]
    lines += ["", "## Timings", "", "| Experiment | Seconds |", "|---|---|"]
    lines += [f"| {key} | {seconds:.1f} |" for key, seconds in run.timings.items()]
    path = run.out_dir / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path
