"""The benchmark: any agent on the paper's tasks, on held-out test layouts, over independent
demonstration sets, in parallel processes or as Ray tasks.

A run is a list of jobs, one per task, agent and demonstration set. A job records the set's
teacher demonstrations (in memory), trains the agent on them (agents that learn from
demonstrations), and plays the set's rollouts on its own test layouts (``protocol``). Jobs are
pure functions of their arguments, so the same seed gives the same results whatever the
executor or the number of workers; results are pooled over sets, never picked.

>>> [round(bound, 3) for bound in wilson_interval(8, 10)]
[0.49, 0.943]
"""

from __future__ import annotations

import functools
import importlib
import math
import os
import re
import signal
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from psl_gym.agents.loading import TEACHER, check_agent_env, make_env_and_policy, make_policy
from psl_gym.agents.psl_agent import FALLBACKS
from psl_gym.data.datasets import Demonstrations
from psl_gym.data.episodes import EpisodeRecorder, run_episode
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.envs.registration import make_env
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.errors import TERMINATING_SIGNALS, InputError, Terminated
from psl_gym.experiments import protocol
from psl_gym.experiments.evaluation import STUCK_AFTER_S, StuckDetector

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate: it stays inside [0, 1] and is honest at
    rates near 0 or 1 and for small samples, where the normal approximation is not. (Three
    lines of arithmetic: not worth a statistics dependency.)"""
    if trials <= 0:
        return (0.0, 1.0)
    rate = successes / trials
    centre = (rate + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(rate * (1 - rate) / trials + z * z / (4 * trials * trials))
    half /= 1 + z * z / trials
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, where
    high = 1.0 if successes == trials else min(1.0, centre + half)  # rounding would not be
    return (low, high)


# ------------------------------------------------------------------ agents


def _encoder(fields: dict[str, float] | None) -> Any:
    """The EventEncoder with ``fields`` differing from its defaults (None: the default)."""
    from psl_gym.agents.encoding import EventEncoder

    return None if fields is None else EventEncoder(**fields)


def _psl_trainer(fallback: str) -> Callable[..., Any]:
    def train(
        demos: Demonstrations, encoder: dict[str, float] | None = None, **options: Any
    ) -> Any:
        """``encoder``: the EventEncoder's fields that differ from its defaults."""
        from psl_gym.experiments.training import fit_psl

        return fit_psl(demos, fallback=fallback, encoder=_encoder(encoder), **options)

    return train


def _contexts_trainer(
    demos: Demonstrations,
    fallback: str = "nearest",
    encoder: dict[str, float] | None = None,
    **options: Any,
) -> Any:
    """The PSL family's options (the libraries' training, the encoder) and the context
    agent's own (``lengths``, ``fraction``, ...)."""
    from psl_gym.experiments.recognition import fit_contexts

    return fit_contexts(demos, fallback=fallback, encoder=_encoder(encoder), **options)


def _bc_trainer(demos: Demonstrations, **options: Any) -> Any:
    from psl_gym.experiments.training import fit_bc

    return fit_bc(demos, **options)


# Agents trained per demonstration set: name -> trainer(demonstrations, **options) -> policy.
# Later agents add themselves here; anything else an agent name can be is a file, or the
# teacher. ``options`` are the run's training options, per family of agents (``plan``).
TRAINED_AGENTS: dict[str, Callable[..., Any]] = {
    "psl": _psl_trainer("nearest"),
    **{f"psl-{fallback}": _psl_trainer(fallback) for fallback in FALLBACKS},
    "psl-contexts": _contexts_trainer,  # one library per task's demonstrations, Task 4 on top
    "psl-contexts-repeat": functools.partial(_contexts_trainer, fallback="repeat"),
    "bc": _bc_trainer,
}


# Trainers that draw random numbers (initial weights, minibatches): each job seeds them with its
# set's first demonstration seed, so that sets and runs are independent draws of them too.
SEEDED_TRAINERS = ("bc",)


# Your own learner: MODULE:FUNCTION, e.g. "mylearner:train" or "my.package.learners:fit" (a
# module name beginning with a letter: matplotlib's legend drops labels that begin with "_").
TRAINER_SPEC = re.compile(r"[A-Za-z][\w.]*:[A-Za-z_]\w*")


def trainer_of(agent: str) -> Callable[..., Any] | None:
    """The function that trains ``agent`` on one set's demonstrations, ``trainer(demos,
    **options) -> policy`` (anything with SB3's ``predict``): a built-in agent's, or for
    ``MODULE:FUNCTION`` that function (your own learner, imported from the working directory or
    the installed packages); None for the teacher and agent files. ``InputError`` for a module
    that does not import or a function it does not have."""
    if agent in TRAINED_AGENTS:
        return TRAINED_AGENTS[agent]
    if agent == TEACHER or os.path.isfile(agent) or not TRAINER_SPEC.fullmatch(agent):
        return None
    module_name, _, function_name = agent.partition(":")
    try:
        module = _import_from_working_directory(module_name)
    except Exception as exc:  # the user's module: its own error, named
        raise InputError(
            f"agent {agent!r}: cannot import {module_name!r} ({type(exc).__name__}: {exc})"
        ) from None
    trainer = getattr(module, function_name, None)
    if not callable(trainer):
        raise InputError(f"agent {agent!r}: {module_name} has no function {function_name!r}")
    return trainer


def _import_from_working_directory(module_name: str) -> Any:
    """The module, from the installed packages or else from the working directory. That goes at
    the end of ``sys.path``, not at its start as ``python -m`` puts it, so that a file there
    cannot hide a package psl-gym imports; forked workers inherit the imported module."""
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        top = module_name.partition(".")[0]
        if exc.name != top or os.getcwd() in sys.path:
            raise
    sys.path.append(os.getcwd())
    return importlib.import_module(module_name)


def check_agent(agent: str) -> str:
    """``agent`` if it is the teacher, a trained agent's name, ``MODULE:FUNCTION`` (a trainer of
    your own, :func:`trainer_of`) or an existing file."""
    if agent == TEACHER or os.path.isfile(agent) or trainer_of(agent) is not None:
        return agent
    names = ", ".join([TEACHER, *TRAINED_AGENTS])
    raise InputError(
        f"unknown agent {agent!r}: one of {names}, MODULE:FUNCTION (a trainer of your own), "
        "or an agent file"
    )


# ------------------------------------------------------------------ jobs


@dataclass(frozen=True)
class Job:
    """One task, agent and demonstration set (or, for an agent file or the teacher, one chunk
    of rollouts): the demonstrations to learn from and the layouts to play."""

    env_id: str
    agent: str
    set_index: int
    layout_seeds: tuple[int, ...]
    demonstration_seeds: tuple[tuple[str, tuple[int, ...]], ...] = ()  # (env id, seeds) each
    options: tuple[tuple[str, Any], ...] = ()  # the trainer's options, as (name, value) pairs


@dataclass
class EpisodeOutcome:
    """What one rollout came to, for every agent alike."""

    seed: int
    success: bool
    clean_success: bool  # success with no stage in wall contact
    stuck: bool  # needed help: stood still for STUCK_AFTER_S without completing the task
    steps: int
    contact_stages: int  # stages that ended in wall contact
    no_match: int | None  # PSL's fallback stages (None for other agents)
    final_phase: str


@dataclass
class JobResult:
    job: Job
    episodes: list[EpisodeOutcome]
    training: dict[str, Any] = field(default_factory=dict)
    max_speed: int | None = None  # the env's, as the policy set it (native units)


def demonstrations(
    seeds_by_env: Iterable[tuple[str, Sequence[int]]],
    demonstrator: Callable[[str, Any], Any] | None = None,
) -> Demonstrations:
    """The scripted teacher's episodes on the given seeds (with its occasional mistakes, as
    ``psl-gym record`` records them), kept in memory. ``demonstrator(env_id, env)``: another
    policy to record instead (development probes)."""
    episodes: list[EpisodeRecorder] = []
    max_speeds: list[int] = []
    env_ids: list[str] = []
    episode_env_ids: list[str] = []
    for env_id, seeds in seeds_by_env:
        env = make_env(env_id)
        try:
            teacher = (
                make_policy(TEACHER, env) if demonstrator is None else demonstrator(env_id, env)
            )
            for seed in seeds:
                episodes.append(run_episode(env, teacher, seed=seed))
                max_speeds.append(int(env.unwrapped.max_speed))
                episode_env_ids.append(env_id)
        finally:
            env.close()
        env_ids.append(env_id)
    return Demonstrations(
        episodes, max_speeds, env_ids, observation_space(), action_space(), episode_env_ids
    )


def what_the_robot_recorded(demos: Demonstrations) -> Demonstrations:
    """``demos`` without the simulator's per-stage infos (pose, phase, contact, the hands): a
    learner under the benchmark learns from what a real robot's recording holds, the
    observations, actions, rewards and episode ends, whatever learner it is."""
    episodes = [replace(episode, infos=[{} for _ in episode.infos]) for episode in demos.episodes]
    return replace(demos, episodes=episodes)


def play(env: Any, policy: Any, seed: int) -> EpisodeOutcome:
    """One rollout, deterministic as SB3's ``evaluate_policy``; a stuck robot ends it."""
    detector = StuckDetector(STUCK_AFTER_S)
    before = getattr(policy, "no_match_count", None)
    episode = run_episode(env, policy, seed=seed, deterministic=True, stop=detector.update)
    infos = episode.infos[1:]  # one per stage; the first is reset's
    success = any(bool(info.get("is_success", False)) for info in infos)
    contacts = sum(bool(info.get("collision", False)) for info in infos)
    return EpisodeOutcome(
        seed=seed,
        success=success,
        clean_success=success and contacts == 0,
        stuck=detector.stuck,
        steps=len(episode),
        contact_stages=contacts,
        no_match=None if before is None else policy.no_match_count - before,
        final_phase=str(episode.infos[-1].get("phase")),
    )


def run_job(job: Job) -> JobResult:
    """Train (where the agent learns from demonstrations) and play one job's rollouts.

    On one BLAS thread: numpy's OpenBLAS threads spin between calls and would take the core of
    the next worker (2 workers gave 1.57x the throughput of 1 with them, 1.85x without).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_job(job)


def job_policy(job: Job) -> tuple[Any, Demonstrations | None]:
    """The policy a job plays and the demonstrations it learned from: an agent that learns is
    trained on the job's set (``plan`` gave it demonstration seeds); the teacher and agent files
    are their names (None)."""
    if not job.demonstration_seeds:
        return job.agent, None
    trainer = trainer_of(job.agent)
    if trainer is None:  # e.g. a file of that name on this node only
        raise InputError(f"agent {job.agent!r} was planned as a learner but has no trainer")
    demos = demonstrations(job.demonstration_seeds)
    policy = trainer(what_the_robot_recorded(demos), **dict(job.options))
    if not hasattr(policy, "predict") or isinstance(policy, type):
        raise InputError(
            f"agent {job.agent!r} returned {type(policy).__name__} for set {job.set_index}, "
            "not a policy with SB3's predict(observation, state, episode_start, deterministic)"
        )
    return policy, demos


def _run_job(job: Job) -> JobResult:
    started = time.perf_counter()
    policy, demos = job_policy(job)
    training: dict[str, Any] = {}
    if demos is not None:
        training = {
            "statistics": policy.statistics() if hasattr(policy, "statistics") else None,
            "episodes": len(demos.episodes),
            "demonstration_s": sum(len(e) for e in demos.episodes) * STAGE_DURATION_S,
            "seconds": time.perf_counter() - started,
        }
    env, policy = make_env_and_policy(job.env_id, policy, {})
    try:
        episodes = [play(env, policy, seed) for seed in job.layout_seeds]
        max_speed = int(env.unwrapped.max_speed)
    finally:
        env.close()
    return JobResult(job, episodes, training, max_speed)


def plan(
    env_ids: Sequence[str],
    agents: Sequence[str],
    *,
    sets: int,
    rollouts: int,
    seed: int = 0,
    layouts: str = "test",
    scale: protocol.Scale = protocol.PAPER_SCALE,
    options: dict[str, dict[str, Any]] | None = None,
) -> list[Job]:
    """The jobs of a run: per task and agent, ``sets`` demonstration sets of ``rollouts``
    layouts each (the teacher: the same layouts; an agent file, evaluated as it is: set 0's
    ``rollouts`` layouts, ``sets`` ignored).

    ``options``: training options per family, e.g. ``{"psl": {"max_passes": 20}, "bc":
    {"gradient_steps": 1000}}``; ``psl-repeat`` takes the options of ``psl``.
    """
    for env_id in env_ids:
        if env_id not in protocol.TASKS:
            raise InputError(f"{env_id!r} is not a benchmark task: one of {protocol.TASKS}")
    for count, name, limit in (
        (sets, "--sets", protocol.MAX_SETS),
        (rollouts, "--rollouts", protocol.MAX_PER_SET),
    ):
        if not 1 <= count <= limit:
            raise InputError(f"{name} must be from 1 to {limit}, got {count}")
    try:
        protocol.check_run_seed(seed)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    jobs = []
    for agent in agents:
        check_agent(agent)
        trained = trainer_of(agent) is not None
        is_file = agent != TEACHER and not trained
        if is_file:
            _check_agent_file(agent, env_ids)
        for env_id in env_ids:
            for set_index in range(1 if is_file else sets):  # a file: as it is, set 0's layouts
                demo_seeds: tuple[tuple[str, tuple[int, ...]], ...] = ()
                if trained:
                    demo_seeds = tuple(
                        (task, tuple(protocol.demonstration_seeds(task, set_index, count, seed)))
                        for task, count in protocol.training_demonstrations(env_id, scale)
                    )
                layout_seeds = protocol.layout_seeds(env_id, set_index, rollouts, seed, layouts)
                job_options = _options_of(agent, options) if trained else {}
                if agent in SEEDED_TRAINERS:  # its own draws differ by set and run, as the demos
                    job_options.setdefault("seed", demo_seeds[0][1][0])
                jobs.append(
                    Job(
                        env_id,
                        agent,
                        set_index,
                        tuple(layout_seeds),
                        demo_seeds,
                        tuple(sorted(job_options.items())),
                    )
                )
    return jobs


def _check_agent_file(path: str, env_ids: Sequence[str]) -> None:
    """Load an agent file and check its tasks before any job runs: found by its own job, a
    mismatch would stop the run after the other jobs had played."""
    policy = make_policy(path, env=None)
    for env_id in env_ids:
        try:
            check_agent_env(policy, env_id)
        except InputError:
            raise InputError(
                f"{path} was trained on {list(policy.env_ids)}, not on {env_id}: the benchmark "
                "plays an agent file on its own tasks only"
            ) from None


def _options_of(agent: str, options: dict[str, dict[str, Any]] | None) -> dict[str, Any]:
    options = options or {}
    return dict(options.get(agent) or options.get(agent.split("-")[0]) or {})


# ------------------------------------------------------------------ pooling


def summarize(results: Sequence[JobResult]) -> list[dict[str, Any]]:
    """Pool the jobs' rollouts per task and agent: rates with Wilson 95 % intervals, the rates
    per demonstration set and the spread of the clean success rate over them, and the speeds
    the rollouts drove at (a policy with a ``max_speed`` sets the env's)."""
    groups: dict[tuple[str, str], list[JobResult]] = {}
    for result in results:
        groups.setdefault((result.job.env_id, result.job.agent), []).append(result)
    rows = []
    for (env_id, agent), group in groups.items():
        episodes = [episode for result in group for episode in result.episodes]
        n = len(episodes)
        successes = sum(e.success for e in episodes)
        clean = sum(e.clean_success for e in episodes)
        minutes = sum(e.steps for e in episodes) * STAGE_DURATION_S / 60
        no_match = [e.no_match for e in episodes if e.no_match is not None]
        by_set = [sum(e.success for e in r.episodes) / len(r.episodes) for r in group if r.episodes]
        clean_by_set = [
            sum(e.clean_success for e in r.episodes) / len(r.episodes) for r in group if r.episodes
        ]
        rows.append(
            {
                "env_id": env_id,
                "agent": agent,
                "sets": len(group),
                "rollouts": n,
                "success_rate": successes / n,
                "clean_success_rate": clean / n,
                "success_ci95": list(wilson_interval(successes, n)),
                "clean_ci95": list(wilson_interval(clean, n)),
                "stuck_rate": sum(e.stuck for e in episodes) / n,
                "contact_per_min": sum(e.contact_stages for e in episodes) / minutes,
                "fallback_rate": (
                    sum(no_match) / sum(e.steps for e in episodes) if no_match else None
                ),
                "success_by_set": by_set,
                "clean_by_set": clean_by_set,
                "set_spread": [min(clean_by_set), max(clean_by_set)],
                "max_speeds": sorted({r.max_speed for r in group if r.max_speed is not None}),
            }
        )
    return rows


# ------------------------------------------------------------------ executors


class WorkerDied(ChildProcessError):
    """A worker process died mid-job (killed, or out of memory): the run stops there, and the
    jobs finished before are kept, as for Ctrl-C (an ``OSError``: the CLI reports it plainly)."""


def run_jobs(
    jobs: Sequence[Job],
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    use_ray: bool = False,
    on_result: Callable[[Any], None] | None = None,
    run: Callable[[Any], Any] | None = None,
    cost: Callable[[Any], int] | None = None,
) -> tuple[list[Any], KeyboardInterrupt | WorkerDied | None]:
    """Run ``jobs`` and return their results in job order, and what stopped the run early
    (Ctrl-C, SIGTERM or SIGHUP, or :class:`WorkerDied`; ``None``: every job finished).

    ``workers``: processes (default: every core; 1 runs in this process). ``use_ray``: Ray
    tasks instead, on the cluster at ``ray_address`` (None: a local Ray instance). Ctrl-C stops
    the workers; the results finished by then are returned, marked partial. ``run`` and
    ``cost`` (its stages at most): another experiment's jobs (default :func:`run_job`,
    :func:`expected_cost`).
    """
    run, cost = run or run_job, cost or expected_cost
    done: dict[int, JobResult] = {}

    def finished(index: int, result: JobResult) -> None:
        done[index] = result
        if on_result is not None:
            on_result(result)

    interrupt = None
    try:
        if use_ray:
            from psl_gym.experiments.ray_runner import run_on_ray

            run_on_ray(jobs, run, finished, cost=cost, address=ray_address)
        elif (workers or os.cpu_count() or 1) == 1 or len(jobs) == 1:
            for index, job in enumerate(jobs):
                finished(index, run(job))
        else:
            _run_in_processes(jobs, workers or os.cpu_count() or 1, finished, run, cost)
    except (KeyboardInterrupt, WorkerDied) as stopped:  # Ctrl-C, SIGTERM (Terminated), a kill
        interrupt = stopped
    return [done[i] for i in sorted(done)], interrupt


def episode_limit(env_id: str) -> int:
    """The most stages an episode of ``env_id`` takes (its registered time limit)."""
    from gymnasium import registry

    return registry[env_id].max_episode_steps or 1


def expected_cost(job: Job) -> int:
    """A job's stages at most (rollouts and demonstrations at their time limits): longest jobs
    start first, so no worker is left with a long one at the end."""
    demos = sum(len(seeds) * episode_limit(env_id) for env_id, seeds in job.demonstration_seeds)
    return len(job.layout_seeds) * episode_limit(job.env_id) + demos


def _run_in_processes(
    jobs: Sequence[Any],
    workers: int,
    finished: Callable[[int, Any], None],
    run: Callable[[Any], Any],
    cost: Callable[[Any], int],
) -> None:
    import concurrent.futures
    import multiprocessing

    # fork: the workers start at once and inherit the registered envs
    context = multiprocessing.get_context("fork")
    pool = concurrent.futures.ProcessPoolExecutor(
        min(workers, len(jobs)), mp_context=context, initializer=_leave_signals_to_the_parent
    )
    try:
        order = sorted(range(len(jobs)), key=lambda i: -cost(jobs[i]))
        futures = {pool.submit(run, jobs[index]): index for index in order}
        for future in concurrent.futures.as_completed(futures):
            try:
                result = future.result()
            except concurrent.futures.process.BrokenProcessPool as exc:
                raise WorkerDied(
                    "a worker process died (killed, or out of memory?); the jobs finished "
                    "before are kept"
                ) from exc
            finished(futures[future], result)
    except BaseException:
        # taken before shutdown, which sets the pool's _processes to None
        processes = getattr(pool, "_processes", None) or {}
        pool.shutdown(wait=False, cancel_futures=True)
        for process in list(processes.values()):
            process.terminate()  # a rollout in progress would hold the run for minutes
        raise
    pool.shutdown()


def _leave_signals_to_the_parent() -> None:
    """A worker ignores Ctrl-C (the terminal sends it to the whole process group) and dies at
    once of SIGTERM or SIGHUP: the parent handles them and terminates its workers (SIGTERM),
    which would otherwise print a traceback each from the parent's handlers they inherit. A
    SIGHUP the parent ignores (``nohup``) stays ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in TERMINATING_SIGNALS:
        if signum == signal.SIGTERM or signal.getsignal(signum) is not signal.SIG_IGN:
            signal.signal(signum, signal.SIG_DFL)


def benchmark(
    env_ids: Sequence[str],
    agents: Sequence[str],
    *,
    sets: int = protocol.BENCHMARK_SETS,
    rollouts: int = protocol.BENCHMARK_ROLLOUTS,
    seed: int = 0,
    layouts: str = "test",
    workers: int | None = None,
    use_ray: bool = False,
    ray_address: str | None = None,
    progress: bool = False,
) -> tuple[dict[str, Any], list[JobResult]]:
    """Run the protocol for every task and agent: the JSON-ready summary, and every job's
    results (for the per-rollout CSV).

    ``{"protocol": ..., "partial": bool, "results": [row per task and agent]}``: each row has
    ``env_id``, ``agent``, ``sets``, ``rollouts``, ``success_rate``, ``clean_success_rate``,
    ``success_ci95``, ``clean_ci95`` (``[low, high]``), ``stuck_rate``, ``contact_per_min``,
    ``fallback_rate`` (PSL's no-match stages per stage) and the rates per set.
    """
    jobs = plan(env_ids, agents, sets=sets, rollouts=rollouts, seed=seed, layouts=layouts)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="benchmark", unit="set")
    try:
        results, interrupt = run_jobs(
            jobs,
            workers=workers,
            use_ray=use_ray,
            ray_address=ray_address,
            on_result=None if bar is None else (lambda _: bar.update()),
        )
    finally:
        if bar is not None:
            bar.close()
    summary = summary_of(
        results, len(jobs), layouts=layouts, seed=seed, sets=sets, rollouts=rollouts
    )
    summary["terminated"] = isinstance(interrupt, Terminated)
    # which signal terminated it (SIGTERM, SIGHUP), for the exit status; None if none did
    summary["signal"] = (
        signal.Signals(interrupt.signum).name if isinstance(interrupt, Terminated) else None
    )
    summary["worker_died"] = isinstance(interrupt, WorkerDied)
    return summary, results


def summary_of(
    results: Sequence[JobResult], jobs: int, *, layouts: str, seed: int, sets: int, rollouts: int
) -> dict[str, Any]:
    """The JSON-ready summary of a run's results (``partial`` when not every job finished)."""
    return {
        "protocol": {
            "layouts": layouts,
            "seed": seed,
            "sets": sets,
            "rollouts_per_set": rollouts,
            "seed_ranges": protocol.seed_ranges(seed),
        },
        "partial": len(results) < jobs,
        "jobs": jobs,
        "jobs_done": len(results),
        "results": summarize(results),
    }


def episodes_of(results: Sequence[JobResult]) -> list[dict[str, Any]]:
    """Every rollout as a plain dict (for the CSV)."""
    return [
        {"env_id": r.job.env_id, "agent": r.job.agent, "set": r.job.set_index, **asdict(e)}
        for r in results
        for e in r.episodes
    ]


__all__ = [
    "TRAINED_AGENTS",
    "EpisodeOutcome",
    "Job",
    "JobResult",
    "benchmark",
    "check_agent",
    "episode_limit",
    "episodes_of",
    "job_policy",
    "plan",
    "run_job",
    "run_jobs",
    "summarize",
    "summary_of",
    "trainer_of",
    "wilson_interval",
]
