"""The experiments of ``psl-gym reproduce``, one function per report section.

Each section function runs its experiment for a :class:`Run`, keeps what later sections need in
it (datasets, benchmark results, the agents of set 0) and returns the section's markdown; the
order of the sections and the report are :mod:`psl_gym.experiments.reproduce`'s.
"""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from psl_gym.agents.encoding import DEFAULT_HYSTERESIS
from psl_gym.agents.psl_agent import DEFAULT_FALLBACK, FALLBACKS
from psl_gym.experiments import protocol
from psl_gym.experiments.protocol import (
    CORRIDOR,
    DELIVERY,
    LOAD,
    PAPER_DEMONSTRATIONS,
    PAPER_OUTCOME,
    PAPER_TABLE1,
    TASK_LABELS,
    TASKS,
    UNLOAD,
    Scale,
    task_stem,
    training_sets,
)
from psl_gym.fileio import atomic_output, write_text_atomic
from psl_gym.learners.psl import MAX_PASSES, TARGET_ACCURACY

BC_GRADIENT_STEPS = 1000  # reproduce's budget for BC (its default, 4000, is psl-gym benchmark's)
# The two-layer agent, beside the paper's PSL on Task 4 (on Tasks 1-3 it is PSL: one context).
TWO_LAYER_AGENTS = ("psl-contexts", "psl-contexts-repeat")
RECOGNITION_DEMONSTRATIONS = 10  # held-out teacher demonstrations per task (--quick: rollouts)
RECOGNITION_AFTER_S = 2.0  # Tasks 1-3: the first seconds are not scored (evidence gathers)


@dataclass(frozen=True)
class TrainingOptions:
    """How PSL is trained and how the agent acts where it has no hypothesis."""

    criterion: str = "events"  # the paper: about 98 % of the demonstrated events
    target_accuracy: float = TARGET_ACCURACY
    max_passes: int = MAX_PASSES
    fallback: str = DEFAULT_FALLBACK  # beyond the paper; the benchmark section shows the others
    hysteresis: float = DEFAULT_HYSTERESIS  # the agent's IR encoder (the teacher has none)

    def encoder(self) -> Any:
        """The event encoder PSL learns with."""
        from psl_gym.agents.encoding import EventEncoder

        return EventEncoder(hysteresis=self.hysteresis)

    def psl(self) -> dict[str, Any]:
        """The PSL trainer's options (``benchmark.TRAINED_AGENTS``)."""
        return {
            "criterion": self.criterion,
            "target_accuracy": self.target_accuracy,
            "max_passes": self.max_passes,
            "encoder": {"hysteresis": self.hysteresis},
        }


@dataclass
class Run:
    """Everything one reproduction produced, as the report needs it."""

    out_dir: Path
    scale: Scale
    options: TrainingOptions
    seed: int
    workers: int | None = None
    datasets: dict[str, str] = field(default_factory=dict)  # env id -> dataset id (set 0)
    demo_stats: dict[str, dict[str, float]] = field(default_factory=dict)
    results: list[Any] = field(default_factory=list)  # the benchmark section's JobResults
    summary: dict[str, Any] = field(default_factory=dict)
    agents: dict[str, Any] = field(default_factory=dict)  # PSL on set 0, per task
    context_agent: Any = None  # the two-layer agent on set 0 (the recognition section)
    timings: dict[str, float] = field(default_factory=dict)  # experiment -> seconds
    sections: dict[str, str] = field(default_factory=dict)  # report section -> markdown

    @property
    def psl_agent(self) -> str:
        """The benchmark's name of PSL with the run's fallback (Table 1's agent)."""
        fallback = self.options.fallback
        return "psl" if fallback == DEFAULT_FALLBACK else f"psl-{fallback}"

    def layouts(self, env_id: str, count: int) -> range:
        """Set 0's test layouts of a task."""
        return protocol.layout_seeds(env_id, 0, count, self.seed)


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _progress(total: int) -> Callable[[Any], None]:
    done = [0]

    def tick(_: Any) -> None:
        done[0] += 1
        if done[0] == total or done[0] % max(1, total // 10) == 0:
            log(f"    {done[0]}/{total} sets")

    return tick


def percent(rate: float, interval: Sequence[float] | None = None) -> str:
    text = f"{100 * rate:.0f} %"
    if interval is not None:
        text += f" [{100 * interval[0]:.0f}, {100 * interval[1]:.0f}]"
    return text


# ------------------------------------------------------------------ the experiments


def record_demonstrations(run: Run, progress: bool) -> str:
    """The teacher's demonstration set 0 of every task, as Minari datasets."""
    from psl_gym.experiments.recording import record_dataset

    lines = ["| Task | Demonstrations | Steps | Duration | Paper |", "|---|---|---|---|---|"]
    for env_id in TASKS:
        count = run.scale.demonstrations[env_id]
        dataset_id = f"psl-gym/reproduce/{task_stem(env_id)}-v0"
        dataset = record_dataset(
            env_id,
            dataset_id,
            episodes=count,
            seed=protocol.demonstration_seeds(env_id, 0, count, run.seed)[0],
            overwrite=True,
            progress=progress,
        )
        run.datasets[env_id] = dataset_id
        minutes = dataset.total_steps * 0.1 / 60
        run.demo_stats[env_id] = {"episodes": dataset.total_episodes, "minutes": minutes}
        lines.append(
            f"| {TASK_LABELS[env_id]} ({env_id}) | {dataset.total_episodes} | "
            f"{dataset.total_steps} | {minutes:.1f} min | {PAPER_DEMONSTRATIONS[env_id]} |"
        )
    return "\n".join(lines)


def agents_compared(run: Run) -> list[str]:
    """PSL with each fallback (the default first), the teacher, and BC where SB3 is there."""
    from psl_gym.agents.baseline import require_sb3
    from psl_gym.errors import InputError

    agents = ["psl", *(f"psl-{name}" for name in FALLBACKS if name != DEFAULT_FALLBACK)]
    agents.append("teacher")
    if run.scale.bc:
        try:
            require_sb3()
            agents.append("bc")
        except InputError:
            log("behaviour cloning skipped: Stable-Baselines3 is not installed")
    return agents


def benchmark_section(run: Run, progress: bool) -> str:
    """Every agent on every task under the protocol: pooled rates with 95 % intervals."""
    from psl_gym.experiments.benchmark import plan, run_jobs, summary_of
    from psl_gym.experiments.benchmark_files import plot

    def jobs_of(tasks: Sequence[str], agents: Sequence[str]) -> list[Any]:
        return plan(
            tasks,
            agents,
            sets=run.scale.demonstration_sets,
            rollouts=run.scale.rollouts,
            seed=run.seed,
            scale=run.scale,
            options={"psl": run.options.psl(), "bc": {"gradient_steps": BC_GRADIENT_STEPS}},
        )

    jobs = jobs_of(TASKS, agents_compared(run)) + jobs_of([DELIVERY], TWO_LAYER_AGENTS)
    run.results, interrupt = run_jobs(jobs, workers=run.workers, on_result=_progress(len(jobs)))
    if interrupt is not None:
        raise interrupt
    run.summary = summary_of(
        run.results,
        len(jobs),
        layouts="test",
        seed=run.seed,
        sets=run.scale.demonstration_sets,
        rollouts=run.scale.rollouts,
    )
    rows = run.summary["results"]
    write_text_atomic(run.out_dir / "benchmark.json", json.dumps(run.summary, indent=1) + "\n")
    plot(run.summary, run.out_dir / "benchmark.png")
    lines = [
        "| Task | Agent | Success [95 % CI] | Clean success [95 % CI] | Clean per set | "
        "Stuck | Wall contact / min |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        per_set = ", ".join(f"{100 * rate:.0f}" for rate in row["clean_by_set"])
        lines.append(
            f"| {TASK_LABELS[row['env_id']]} | {row['agent']} | "
            f"{percent(row['success_rate'], row['success_ci95'])} | "
            f"{percent(row['clean_success_rate'], row['clean_ci95'])} | {per_set} | "
            f"{percent(row['stuck_rate'])} | {row['contact_per_min']:.1f} |"
        )
    return "\n".join(lines)


def table1(run: Run) -> str:
    """Table 1: PSL on demonstration set 0 per task (from the benchmark section), beside the
    paper's figures."""
    from psl_gym.experiments.benchmark import summarize

    rows = []
    for result in run.results:
        job = result.job
        if job.agent != run.psl_agent or job.set_index != 0:
            continue
        stats = result.training["statistics"]
        (row,) = summarize([result])
        rows.append(
            {
                "task": TASK_LABELS[job.env_id],
                "env_id": job.env_id,
                "demonstrations": result.training["episodes"],
                "training_events": stats["training_events"],
                "library_size": stats["library_size"],
                "mean_length": round(stats["mean_length"], 2),
                "passes": stats["passes"],
                "rollouts": row["rollouts"],
                "success_rate": row["success_rate"],
                "clean_success_rate": row["clean_success_rate"],
                "clean_ci95": row["clean_ci95"],
                "stuck_rate": row["stuck_rate"],
                "paper_training_events": PAPER_TABLE1[job.env_id][0],
                "paper_library_size": PAPER_TABLE1[job.env_id][1],
                "paper_mean_length": PAPER_TABLE1[job.env_id][2],
                "paper_outcome": PAPER_OUTCOME[job.env_id],
            }
        )
    stream = io.StringIO(newline="")
    writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(run.out_dir / "table1.csv", stream.getvalue())
    lines = [
        "| Task | Training events (paper) | Library size (paper) | Mean \\|h\\| (paper) | "
        "Passes | PSL success | Clean success [95 % CI] | Stuck | Paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['training_events']} ({r['paper_training_events']}) | "
            f"{r['library_size']} ({r['paper_library_size']}) | "
            f"{r['mean_length']:.1f} ({r['paper_mean_length']}) | {r['passes']} | "
            f"{percent(r['success_rate'])} | {percent(r['clean_success_rate'], r['clean_ci95'])}"
            f" | {percent(r['stuck_rate'])} | {r['paper_outcome']} |"
        )
    return "\n".join(lines)


def failures(run: Run) -> str:
    """Where PSL's failed rollouts ended (the task's phase), over every set."""
    lines = ["| Task | Failed rollouts by the phase they ended in |", "|---|---|"]
    for env_id in TASKS:
        ended: dict[str, int] = {}
        for result in run.results:
            if result.job.agent == run.psl_agent and result.job.env_id == env_id:
                for episode in result.episodes:
                    if not episode.success:
                        ended[episode.final_phase] = ended.get(episode.final_phase, 0) + 1
        text = ", ".join(f"{phase} {n}" for phase, n in sorted(ended.items())) or "none"
        lines.append(f"| {TASK_LABELS[env_id]} | {text} |")
    return "\n".join(lines)


def load_sequences(dataset_ids: Sequence[str], encoder: Any = None) -> tuple[Any, list[list[Any]]]:
    """The demonstrations of ``dataset_ids`` and each episode's event sequence."""
    from psl_gym.agents.psl_agent import demonstration_events
    from psl_gym.data.datasets import load_demonstrations

    demos = load_demonstrations(dataset_ids)
    return demos, demonstration_events(demos, encoder)


def fig3(run: Run) -> str:
    """PSL against S-Learning and 1MM on the paper's three cases (Fig. 3)."""
    from psl_gym.experiments.comparison import compare_learners, sine_case

    _, case1 = load_sequences([run.datasets[LOAD]], run.options.encoder())
    _, case2 = load_sequences([run.datasets[DELIVERY]], run.options.encoder())
    cases = {
        "Case 1 (Task 1 demos)": case1,
        "Case 2 (Task 4 demo)": case2[:1],
        "Case 3 (sine)": [sine_case(seed=run.seed)],
    }
    results = compare_learners(cases, out_dir=run.out_dir)
    lines = ["| Case | Events | Learner | Training errors | Model size |", "|---|---|---|---|---|"]
    for result in results:
        events = len(result.accumulated_errors)
        lines.append(
            f"| {result.case} | {events} | {result.learner} | {result.errors} | {result.size} |"
        )
    return "\n".join(lines)


def demonstration_curve(run: Run, progress: bool) -> str:
    """PSL's clean success against the number of demonstrations it learned from (Tasks 1-3),
    each point pooled over independent sets, with its 95 % interval."""
    from psl_gym.experiments.benchmark import plan, run_jobs, summarize

    tasks = (LOAD, CORRIDOR, UNLOAD)
    jobs = []
    for multiple in run.scale.curve_multiples:
        counts = {
            env_id: max(1, round(multiple * run.scale.demonstrations[env_id])) for env_id in tasks
        }
        scale = replace(run.scale, demonstrations={**run.scale.demonstrations, **counts})
        jobs += plan(
            tasks,
            [run.psl_agent],
            sets=run.scale.curve_sets,
            rollouts=run.scale.curve_rollouts,
            seed=run.seed,
            scale=scale,
            options={"psl": run.options.psl()},
        )
    results, interrupt = run_jobs(jobs, workers=run.workers, on_result=_progress(len(jobs)))
    if interrupt is not None:
        raise interrupt
    curves: dict[str, dict[int, dict[str, Any]]] = {env_id: {} for env_id in tasks}
    by_point: dict[tuple[str, int], list[Any]] = {}
    for result in results:
        count = len(result.job.demonstration_seeds[0][1])
        by_point.setdefault((result.job.env_id, count), []).append(result)
    for (env_id, count), group in by_point.items():
        (row,) = summarize(group)
        curves[env_id][count] = row
    _plot_curves(curves, run.out_dir / "demonstrations.png")
    lines = ["| Task | Demonstrations: clean success [95 % CI] |", "|---|---|"]
    for env_id, points in curves.items():
        text = ", ".join(
            f"{n}: {percent(row['clean_success_rate'], row['clean_ci95'])}"
            for n, row in sorted(points.items())
        )
        lines.append(f"| {TASK_LABELS[env_id]} | {text} |")
    return "\n".join(lines)


def _plot_curves(curves: dict[str, dict[int, dict[str, Any]]], path: Path) -> None:
    from psl_gym.experiments.plotting import require_matplotlib

    figure = require_matplotlib()(figsize=(6, 4), layout="constrained")
    ax = figure.subplots()
    for env_id, points in curves.items():
        counts = sorted(points)
        rates = [100 * points[n]["clean_success_rate"] for n in counts]
        low = [
            rate - 100 * points[n]["clean_ci95"][0] for n, rate in zip(counts, rates, strict=True)
        ]
        high = [
            100 * points[n]["clean_ci95"][1] - rate for n, rate in zip(counts, rates, strict=True)
        ]
        ax.errorbar(counts, rates, [low, high], fmt="o-", capsize=3, label=TASK_LABELS[env_id])
    ax.set_xlabel("demonstrations learned from")
    ax.set_ylabel("PSL clean success on test layouts (%)")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    with atomic_output(path) as output:
        figure.savefig(output, format="png", dpi=110)


def coaching_section(run: Run) -> str:
    """Coaching against demonstrations only, from the same 3 demonstrations, every task."""
    from psl_gym.experiments import coaching_study

    jobs = len(TASKS) * run.scale.coaching_runs
    summary = coaching_study.study(
        run.out_dir, scale=run.scale, seed=run.seed, workers=run.workers, on_result=_progress(jobs)
    )
    return coaching_study.table(summary)


def train_set0_agents(run: Run) -> str:
    """PSL on set 0 of every task, from the datasets (the agents Table 1 measured), saved."""
    from psl_gym.experiments.training import fit_psl

    lines = []
    for env_id, dataset_ids in training_sets(run.datasets).items():
        demos, sequences = load_sequences(dataset_ids, run.options.encoder())
        agent = fit_psl(
            demos,
            sequences=sequences,
            encoder=run.options.encoder(),
            target_accuracy=run.options.target_accuracy,
            max_passes=run.options.max_passes,
            criterion=run.options.criterion,
            fallback=run.options.fallback,
        )
        name = f"{task_stem(env_id)}.agent.json.gz"
        agent.save(run.out_dir / name)
        run.agents[env_id] = agent
        lines.append(f"`{name}`: {agent.statistics()['library_size']} hypotheses")
    return ", ".join(lines) + "."


def recognition(run: Run) -> str:
    """The two-layer agent trained on set 0's datasets (Tasks 1-3 its contexts, Task 4's
    demonstration its upper layer), recognizing held-out teacher demonstrations recorded on
    set 0's test layouts: the share of stages per sub-task (by the simulator's phases), as the
    agent recognizes them while driving (online) and with hindsight (offline)."""
    from psl_gym.experiments.benchmark import demonstrations
    from psl_gym.experiments.recognition import recognize_demonstrations, train_contexts

    parts = [run.datasets[task] for task in (LOAD, CORRIDOR, UNLOAD)]
    agent = train_contexts(
        parts,
        [run.datasets[DELIVERY]],
        run.out_dir / "delivery-contexts.agent.json.gz",
        encoder=run.options.encoder(),
        fallback=run.options.fallback,
        target_accuracy=run.options.target_accuracy,
        max_passes=run.options.max_passes,
        criterion=run.options.criterion,
    )
    run.context_agent = agent
    count = min(RECOGNITION_DEMONSTRATIONS, run.scale.rollouts)
    lines = [
        "| Demonstrations | Sub-task (phases) | Stages | Recognized as it: online | offline |",
        "|---|---|---|---|---|",
    ]
    for task in TASKS:
        held = demonstrations([(task, tuple(run.layouts(task, count)))])
        after_s = 0.0 if task == DELIVERY else RECOGNITION_AFTER_S
        report = recognize_demonstrations(agent, held, after_s=after_s)
        hindsight = recognize_demonstrations(agent, held, after_s=after_s, offline=True)
        scored = f"{TASK_LABELS[task]} ({count}" + (f", after {after_s:g} s)" if after_s else ")")
        rows = [(TASK_LABELS[sub_task], row) for sub_task, row in report["per_context"].items()]
        offline = [hindsight["per_context"][sub_task] for sub_task in report["per_context"]]
        if task == DELIVERY:
            rows.append(("all", {"stages": report["stages"], "accuracy": report["accuracy"]}))
            offline.append({"accuracy": hindsight["accuracy"]})
        for (label, row), later in zip(rows, offline, strict=True):
            lines.append(
                f"| {scored} | {label} | {row['stages']} | {percent(row['accuracy'])} | "
                f"{percent(later['accuracy'])} |"
            )
    return "\n".join(lines)


def trajectories(run: Run) -> str:
    """A demonstration beside a repetition on a test layout, per task, and Task 4 by the
    two-layer agent coloured by context: markdown images."""
    from psl_gym.experiments.evaluation import plot_demonstration_and_repetition

    lines = []
    for env_id, agent in run.agents.items():
        name = f"trajectory-{task_stem(env_id)}.png"
        plot_demonstration_and_repetition(
            run.datasets[env_id],
            agent,
            run.out_dir / name,
            env_id=env_id,
            seed=run.layouts(env_id, 1)[0],
        )
        lines.append(f"![{TASK_LABELS[env_id]}: demonstration and repetition]({name})")
    if run.context_agent is not None and DELIVERY in run.datasets:
        name = "trajectory-delivery-contexts.png"
        plot_demonstration_and_repetition(
            run.datasets[DELIVERY],
            run.context_agent,
            run.out_dir / name,
            env_id=DELIVERY,
            seed=run.layouts(DELIVERY, 1)[0],
        )
        lines.append(f"![{TASK_LABELS[DELIVERY]}: the two-layer agent, by context]({name})")
    return "\n\n".join(lines)
