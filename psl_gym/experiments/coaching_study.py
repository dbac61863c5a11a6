"""The coaching experiment: clean success against teacher time, for demonstrations only and for
three demonstrations followed by coaching, from the same start.

Per task and independent run ``r`` (the protocol's demonstration set ``r``) three arms start
from PSL on the set's first ``START_DEMONSTRATIONS`` teacher demonstrations:

- ``demonstrations``: PSL on the set's first N demonstrations; teacher time: their duration.
  One point per coaching point, N the fewest demonstrations that take at least the robot-gated
  arm's teacher time there (equal teacher time, run by run), and one at the paper's minutes
  (``paper_point``);
- ``robot-gated`` (ThriftyDAgger style): coached (:func:`coaching.coach_episode`) with help
  on: the agent asks where its familiarity drops or it predicts no action, and only then does
  the scripted coach come (``steps_in=False``); teacher time and attention: the demonstrations
  and the takeovers;
- ``teacher-gated`` (HG-DAgger style): help off; the teacher watches every stage and takes over
  where it sees the robot against a wall or stuck (the same coach); its attention: every stage
  of the coaching episodes.

Coaching episodes are on demonstration seeds of set ``r`` past any demonstration used
(``protocol.COACHING_SEEDS_FROM``), never on development or test layouts. After K coaching episodes
(``Scale.coaching_episodes``) each agent is played with help off (nobody to help) on the run's
layouts by the benchmark's own player (:func:`benchmark.play`); clean success is pooled over
runs with Wilson intervals. One job per task and run, in the benchmark's processes.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from psl_gym.data.datasets import Demonstrations
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.envs.registration import make_env
from psl_gym.errors import InputError
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.benchmark import EpisodeOutcome, wilson_interval
from psl_gym.experiments.coaching import (
    AGENT,
    DEFAULT_HELP_THRESHOLD,
    DEFAULT_MAX_TAKEOVER_S,
    HAND_BACK_MARGIN,
    ScriptedCoach,
    coach_episode,
)
from psl_gym.fileio import atomic_output, write_text_atomic

START_DEMONSTRATIONS = 3
DEMONSTRATIONS, ROBOT_GATED, TEACHER_GATED = "demonstrations", "robot-gated", "teacher-gated"
ARMS = (DEMONSTRATIONS, ROBOT_GATED, TEACHER_GATED)


@dataclass(frozen=True)
class Settings:
    """How the coach and the agent's help signal are set."""

    help_threshold: float = DEFAULT_HELP_THRESHOLD  # robot-gated: it asks below this
    hand_back_margin: float = HAND_BACK_MARGIN  # the teacher hands back this far above it
    max_takeover_s: float = DEFAULT_MAX_TAKEOVER_S
    foresight_s: float = 0.0  # > 0: the teacher-gated coach also steps in before a crash

    @property
    def hand_back_above(self) -> float:
        return min(1.0, self.help_threshold + self.hand_back_margin)


@dataclass(frozen=True)
class StudyJob:
    """One task and run: the coaching points and the layouts every agent is played on."""

    env_id: str
    run: int  # the demonstration set
    episodes: tuple[int, ...]  # coaching episodes K at each point, increasing
    layout_seeds: tuple[int, ...]
    seed: int = 0  # the protocol's run seed
    settings: Settings = Settings()
    paper_point: bool = True  # demonstrations only at the paper's minutes too


@dataclass
class Point:
    """One agent of one arm: what the teacher gave it and how it played."""

    arm: str
    index: int  # its place on the arm's curve (0: the shared start)
    demonstrations: int
    coaching_episodes: int
    demonstration_s: float
    driven_s: float = 0.0  # the teacher drove (takeovers)
    watched_s: float = 0.0  # the teacher watched (teacher-gated: every coaching stage)
    takeovers: int = 0
    asked: int = 0  # takeovers the agent asked for
    takeover_phases: dict[str, int] = field(default_factory=dict)
    coached_successes: int = 0  # coaching episodes that completed the task
    outcomes: list[EpisodeOutcome] = field(default_factory=list)

    @property
    def teacher_s(self) -> float:
        """Teacher time: the demonstrations and the takeovers."""
        return self.demonstration_s + self.driven_s


@dataclass
class StudyResult:
    job: StudyJob
    points: list[Point]


def check_job(job: StudyJob) -> StudyJob:
    """``job`` if its task, points and layouts make sense (an ``InputError`` otherwise)."""
    if job.env_id not in protocol.TASKS:
        raise InputError(f"{job.env_id!r} is not a benchmark task: one of {protocol.TASKS}")
    episodes = list(job.episodes)
    if not episodes or episodes != sorted(set(episodes)) or episodes[0] < 1:
        raise InputError(f"coaching points must increase from 1, got {job.episodes}")
    if episodes[-1] > protocol.MAX_PER_SET - protocol.COACHING_SEEDS_FROM:
        most = protocol.MAX_PER_SET - protocol.COACHING_SEEDS_FROM
        raise InputError(f"at most {most} coaching episodes")
    if not job.layout_seeds:
        raise InputError("a coaching job needs layouts to play")
    return job


def plan(
    env_ids: Sequence[str],
    *,
    runs: int,
    episodes: Sequence[int],
    rollouts: int,
    seed: int = 0,
    layouts: str = "test",
    settings: Settings = Settings(),
    paper_point: bool = True,
) -> list[StudyJob]:
    """One job per task and run; ``layouts``: ``"test"`` (figures) or ``"development"``."""
    if not 1 <= runs <= protocol.MAX_SETS:
        raise InputError(f"runs must be from 1 to {protocol.MAX_SETS}, got {runs}")
    if not 1 <= rollouts <= protocol.MAX_PER_SET:
        raise InputError(f"rollouts must be from 1 to {protocol.MAX_PER_SET}, got {rollouts}")
    try:
        protocol.check_run_seed(seed)
        jobs = [
            StudyJob(
                env_id,
                run,
                tuple(episodes),
                tuple(protocol.layout_seeds(env_id, run, rollouts, seed, layouts)),
                seed,
                settings,
                paper_point,
            )
            for env_id in env_ids
            for run in range(runs)
        ]
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return [check_job(job) for job in jobs]


# ------------------------------------------------------------------ one job


class _Teacher:
    """The set's demonstrations, recorded once each as they are needed."""

    def __init__(self, env_id: str, seeds: Sequence[int]) -> None:
        self.env_id, self.seeds = env_id, seeds
        self.recorded: list[Demonstrations] = []

    def first(self, count: int) -> Demonstrations:
        while len(self.recorded) < count:
            self.recorded.append(self.record(self.seeds[len(self.recorded)]))
        one = self.recorded[0]
        episodes = [d.episodes[0] for d in self.recorded[:count]]
        return dataclasses.replace(
            one,
            episodes=episodes,
            max_speeds=[one.max_speed] * count,
            episode_env_ids=[self.env_id] * count,
        )

    def record(self, seed: int) -> Demonstrations:
        """One demonstration, on ``seed``."""
        return benchmark.demonstrations([(self.env_id, [seed])])

    def seconds(self, count: int) -> float:
        return sum(len(e) for e in self.first(count).episodes) * STAGE_DURATION_S

    def count_for(self, seconds: float) -> int:
        """The fewest demonstrations (at least the start's) that take ``seconds``."""
        count = START_DEMONSTRATIONS
        while self.seconds(count) < seconds and count < protocol.COACHING_SEEDS_FROM:
            count += 1
        return count


def play(env: Any, agent: Any, layouts: Sequence[int]) -> list[EpisodeOutcome]:
    """The benchmark's rollouts of ``agent`` with help off: nobody is there to help."""
    threshold = agent.help_threshold
    agent.set_help(None, agent.help_tau)
    try:
        return [benchmark.play(env, agent, seed) for seed in layouts]
    finally:
        agent.set_help(threshold, agent.help_tau)


def run_study_job(job: StudyJob) -> StudyResult:
    """Every arm of one task and run (on one BLAS thread, as the benchmark's jobs)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_study_job(check_job(job))


def _run_study_job(job: StudyJob) -> StudyResult:
    from psl_gym.experiments.training import fit_psl

    seeds = protocol.demonstration_seeds(job.env_id, job.run, protocol.MAX_PER_SET, job.seed)
    teacher = _Teacher(job.env_id, seeds)
    start = teacher.first(START_DEMONSTRATIONS)
    start_s = teacher.seconds(START_DEMONSTRATIONS)
    env = make_env(job.env_id)
    try:
        outcomes = play(env, fit_psl(start), job.layout_seeds)
        shared = {"demonstrations": START_DEMONSTRATIONS, "demonstration_s": start_s}
        points = [
            Point(arm, 0, coaching_episodes=0, outcomes=outcomes, **shared)
            for arm in (DEMONSTRATIONS, ROBOT_GATED, TEACHER_GATED)
        ]
        coaching_seeds = protocol.coaching_seeds(job.env_id, job.run, job.episodes[-1], job.seed)
        for arm in (ROBOT_GATED, TEACHER_GATED):
            agent = fit_psl(start)
            agent.set_help(job.settings.help_threshold if arm == ROBOT_GATED else None)
            coach = ScriptedCoach(
                env, foresight_s=job.settings.foresight_s, steps_in=arm == TEACHER_GATED
            )
            tally = Point(arm, 0, START_DEMONSTRATIONS, 0, start_s)
            for played, seed in enumerate(coaching_seeds, start=1):
                episode = coach_episode(
                    env,
                    agent,
                    coach,
                    seed=seed,
                    hand_back_above=job.settings.hand_back_above,
                    max_takeover_s=job.settings.max_takeover_s,
                )
                tally.driven_s += episode.teacher_stages * STAGE_DURATION_S
                # the teacher-gated teacher watches every stage; the robot-gated one only comes
                watched = len(episode.recorder) if arm == TEACHER_GATED else episode.teacher_stages
                tally.watched_s += watched * STAGE_DURATION_S
                tally.takeovers += len(episode.takeovers)
                tally.asked += sum(t.reason == AGENT for t in episode.takeovers)
                tally.coached_successes += episode.success
                for takeover in episode.takeovers:
                    phases = tally.takeover_phases
                    phases[takeover.phase] = phases.get(takeover.phase, 0) + 1
                if played in job.episodes:
                    point = dataclasses.replace(
                        tally,
                        index=job.episodes.index(played) + 1,
                        coaching_episodes=played,
                        takeover_phases=dict(tally.takeover_phases),
                        outcomes=play(env, agent, job.layout_seeds),
                    )
                    points.append(point)
        budgets = [p.teacher_s for p in points if p.arm == ROBOT_GATED and p.index > 0]
        if job.paper_point:
            budgets.append(60.0 * protocol.PAPER_TEACHER_MIN[job.env_id])
        for index, budget in enumerate(budgets, start=1):
            count = teacher.count_for(budget)
            agent = fit_psl(teacher.first(count))
            points.append(
                Point(
                    DEMONSTRATIONS,
                    index,
                    count,
                    0,
                    teacher.seconds(count),
                    outcomes=play(env, agent, job.layout_seeds),
                )
            )
    finally:
        env.close()
    return StudyResult(job, points)


def expected_cost(job: StudyJob) -> int:
    """A job's stages at most: its rollouts at every point and its coaching episodes."""
    limit = benchmark.episode_limit(job.env_id)
    plays = 1 + 3 * len(job.episodes) + job.paper_point
    return limit * (plays * len(job.layout_seeds) + 2 * job.episodes[-1])


def run_study(
    jobs: Sequence[StudyJob], *, workers: int | None = None, on_result: Any = None
) -> list[StudyResult]:
    """Every job, in the benchmark's processes; an interruption is raised again."""
    results, interrupt = benchmark.run_jobs(
        jobs, workers=workers, on_result=on_result, run=run_study_job, cost=expected_cost
    )
    if interrupt is not None:
        raise interrupt
    return results


def study(
    out_dir: str | Path,
    *,
    env_ids: Sequence[str] = protocol.TASKS,
    scale: protocol.Scale = protocol.PAPER_SCALE,
    seed: int = 0,
    layouts: str = "test",
    settings: Settings = Settings(),
    workers: int | None = None,
    on_result: Any = None,
) -> dict[str, Any]:
    """The experiment at ``scale`` (``coaching_runs``, ``coaching_episodes``,
    ``coaching_rollouts``, ``coaching_paper_point``): ``coaching.json`` and ``coaching.png``
    in ``out_dir``; returns the summary (:func:`summarize`)."""
    jobs = plan(
        env_ids,
        runs=scale.coaching_runs,
        episodes=scale.coaching_episodes,
        rollouts=scale.coaching_rollouts,
        seed=seed,
        layouts=layouts,
        settings=settings,
        paper_point=scale.coaching_paper_point,
    )
    summary = {
        "layouts": layouts,
        "seed": seed,
        **summarize(run_study(jobs, workers=workers, on_result=on_result)),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "coaching.json", json.dumps(summary, indent=1) + "\n")
    plot(summary, out / "coaching.png")
    return summary


# ------------------------------------------------------------------ pooling


def summarize(results: Sequence[StudyResult]) -> dict[str, Any]:
    """Each task's points per arm pooled over runs, with Wilson 95 % intervals, and the
    comparisons the experiment is for (``targets``)."""
    groups: dict[tuple[str, str, int], list[Point]] = {}
    for result in results:
        for point in result.points:
            groups.setdefault((result.job.env_id, point.arm, point.index), []).append(point)
    rows = [_pooled(env_id, arm, index, points) for (env_id, arm, index), points in groups.items()]
    rows.sort(key=lambda r: (protocol.TASKS.index(r["env_id"]), ARMS.index(r["arm"]), r["index"]))
    return {
        "runs": len({r.job.run for r in results}),
        "rollouts_per_run": len(results[0].job.layout_seeds) if results else 0,
        "settings": dataclasses.asdict(results[0].job.settings) if results else {},
        "start_demonstrations": START_DEMONSTRATIONS,
        "points": rows,
        "targets": targets(rows),
    }


def _pooled(env_id: str, arm: str, index: int, points: list[Point]) -> dict[str, Any]:
    outcomes = [o for p in points for o in p.outcomes]
    n = len(outcomes)
    clean = sum(o.clean_success for o in outcomes)
    successes = sum(o.success for o in outcomes)
    runs = len(points)
    phases: dict[str, int] = {}
    for point in points:
        for phase, count in point.takeover_phases.items():
            phases[phase] = phases.get(phase, 0) + count
    failed: dict[str, int] = {}
    for outcome in outcomes:
        if not outcome.clean_success:
            key = f"{outcome.final_phase}{' (contact)' if outcome.success else ''}"
            failed[key] = failed.get(key, 0) + 1
    minutes = [p.teacher_s / 60 for p in points]
    return {
        "env_id": env_id,
        "arm": arm,
        "index": index,
        "runs": runs,
        "rollouts": n,
        "demonstrations": sum(p.demonstrations for p in points) / runs,
        "coaching_episodes": points[0].coaching_episodes,
        "teacher_min": sum(minutes) / runs,
        "teacher_min_range": [min(minutes), max(minutes)],
        "driven_s": sum(p.driven_s for p in points) / runs,
        "watched_s": sum(p.watched_s for p in points) / runs,
        "takeovers": sum(p.takeovers for p in points) / runs,
        "asked": sum(p.asked for p in points) / runs,
        "takeover_phases": phases,
        "coached_successes": sum(p.coached_successes for p in points),
        "clean_success_rate": clean / n,
        "clean_ci95": list(wilson_interval(clean, n)),
        "success_rate": successes / n,
        "stuck_rate": sum(o.stuck for o in outcomes) / n,
        "failures": failed,
    }


def targets(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per task: robot-gated coaching at the last point within the paper's teacher minutes;
    coaching against demonstrations only at equal teacher time (point by point); and the
    teacher's attention, robot-gated against teacher-gated, at each point."""
    out: dict[str, Any] = {}
    for env_id in protocol.TASKS:
        arm = {
            name: {r["index"]: r for r in rows if r["env_id"] == env_id and r["arm"] == name}
            for name in ARMS
        }
        if not arm[ROBOT_GATED]:
            continue
        coached = [r for i, r in sorted(arm[ROBOT_GATED].items()) if i > 0]
        within = [r for r in coached if r["teacher_min"] <= protocol.PAPER_TEACHER_MIN[env_id]]
        equal_time = [
            {
                "coaching_episodes": r["coaching_episodes"],
                "teacher_min": [r["teacher_min"], arm[DEMONSTRATIONS][r["index"]]["teacher_min"]],
                "coached": r["clean_success_rate"],
                "demonstrations_only": arm[DEMONSTRATIONS][r["index"]]["clean_success_rate"],
                "gain_points": 100
                * (r["clean_success_rate"] - arm[DEMONSTRATIONS][r["index"]]["clean_success_rate"]),
            }
            for r in coached
            if r["index"] in arm[DEMONSTRATIONS]
        ]
        attention = [
            {
                "coaching_episodes": r["coaching_episodes"],
                "robot_gated": _attention(r),
                "teacher_gated": _attention(arm[TEACHER_GATED][r["index"]]),
            }
            for r in coached
            if r["index"] in arm[TEACHER_GATED]
        ]
        last = within[-1] if within else None
        out[env_id] = {
            "paper_teacher_min": protocol.PAPER_TEACHER_MIN[env_id],
            "within_paper_minutes": None
            if last is None
            else {
                "coaching_episodes": last["coaching_episodes"],
                "teacher_min": last["teacher_min"],
                "clean_success_rate": last["clean_success_rate"],
                "clean_ci95": last["clean_ci95"],
            },
            "equal_time": equal_time,
            "attention": attention,
        }
    return out


def _attention(row: dict[str, Any]) -> dict[str, Any]:
    return {
        "clean_success_rate": row["clean_success_rate"],
        "takeovers": row["takeovers"],
        "asked": row["asked"],
        "driven_s": row["driven_s"],
        "watched_s": row["watched_s"],
    }


# ------------------------------------------------------------------ the figure and table


def plot(summary: dict[str, Any], path: str | Path) -> None:
    """Clean success against teacher minutes, one line per arm, one panel per task."""
    from psl_gym.experiments.plotting import require_matplotlib

    tasks = [t for t in protocol.TASKS if any(r["env_id"] == t for r in summary["points"])]
    figure = require_matplotlib()(figsize=(3.2 * len(tasks), 3.4), layout="constrained")
    axes = figure.subplots(1, len(tasks), squeeze=False)[0]
    styles = {DEMONSTRATIONS: "o-", ROBOT_GATED: "s-", TEACHER_GATED: "^--"}
    for ax, env_id in zip(axes, tasks, strict=True):
        for arm in ARMS:
            rows = [r for r in summary["points"] if r["env_id"] == env_id and r["arm"] == arm]
            rows.sort(key=lambda r: r["teacher_min"])
            x = [r["teacher_min"] for r in rows]
            y = [100 * r["clean_success_rate"] for r in rows]
            low = [v - 100 * r["clean_ci95"][0] for v, r in zip(y, rows, strict=True)]
            high = [100 * r["clean_ci95"][1] - v for v, r in zip(y, rows, strict=True)]
            ax.errorbar(x, y, [low, high], fmt=styles[arm], capsize=2, ms=4, label=arm)
        ax.axvline(protocol.PAPER_TEACHER_MIN[env_id], color="grey", lw=0.8, ls=":")
        ax.set_title(protocol.TASK_LABELS[env_id], fontsize="medium")
        ax.set_xlabel("teacher minutes")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("clean success, test layouts (%)")
    axes[0].legend(fontsize="x-small")
    with atomic_output(Path(path)) as output:
        figure.savefig(output, format="png", dpi=110)


def table(summary: dict[str, Any]) -> str:
    """The points as a markdown table (success: the task completed, wall contact or not)."""
    lines = [
        "| Task | Arm | Demos + coaching episodes | Teacher min | Takeovers (asked) | "
        "Driven s | Watched s | Clean success [95 % CI] | Success |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in summary["points"]:
        if r["arm"] != DEMONSTRATIONS and r["index"] == 0:
            continue  # the shared start: the demonstrations row
        coached = r["arm"] != DEMONSTRATIONS
        lines.append(
            f"| {protocol.TASK_LABELS[r['env_id']]} | {r['arm']} | "
            f"{r['demonstrations']:.1f} + {r['coaching_episodes']} | {r['teacher_min']:.2f} | "
            + (f"{r['takeovers']:.1f} ({r['asked']:.1f}) | " if coached else "- | ")
            + (f"{r['driven_s']:.0f} | {r['watched_s']:.0f} | " if coached else "- | - | ")
            + f"{100 * r['clean_success_rate']:.0f} % [{100 * r['clean_ci95'][0]:.0f}, "
            f"{100 * r['clean_ci95'][1]:.0f}] | {100 * r['success_rate']:.0f} % |"
        )
    return "\n".join(lines)


__all__ = [
    "ARMS",
    "Point",
    "Settings",
    "StudyJob",
    "StudyResult",
    "plan",
    "play",
    "plot",
    "run_study",
    "run_study_job",
    "study",
    "summarize",
    "table",
]
