"""The tasks and the seeds of the experiments: one place for the facts every experiment shares.

Task ids, their labels and file stems, the paper's figures and demonstrations (its Sect. 4 and
Table 1), the seed ranges of demonstrations and evaluation layouts, and how big a run is.
"""

from __future__ import annotations

from dataclasses import dataclass

LOAD, CORRIDOR, UNLOAD, DELIVERY = (
    "KheperaLoad-v0",
    "KheperaCorridor-v0",
    "KheperaUnload-v0",
    "KheperaDelivery-v0",
)


TASKS = (LOAD, CORRIDOR, UNLOAD, DELIVERY)


TASK_LABELS = {LOAD: "Task 1", CORRIDOR: "Task 2", UNLOAD: "Task 3", DELIVERY: "Task 4"}


# The paper's Table 1: training events, library size, mean |h|; its demonstrations (Sect. 4.1).
PAPER_TABLE1 = {
    LOAD: (3102, 4049, 9.81),
    CORRIDOR: (10419, 30517, 16.0),
    UNLOAD: (5518, 8797, 11.0),
    DELIVERY: (26476, 38029, 15.0),
}


# The paper's minutes of demonstration per task (Sect. 4.1; Task 4: Tasks 1-3's and its own
# 2-minute demonstration of the whole task).
PAPER_TEACHER_MIN = {LOAD: 2.6, CORRIDOR: 8.7, UNLOAD: 4.6, DELIVERY: 2.6 + 8.7 + 4.6 + 2.0}
PAPER_DEMONSTRATIONS = {
    LOAD: f"7 demos, ~{PAPER_TEACHER_MIN[LOAD]} min",
    CORRIDOR: f"~{PAPER_TEACHER_MIN[CORRIDOR]} min",
    UNLOAD: f"9 demos, ~{PAPER_TEACHER_MIN[UNLOAD]} min",
    DELIVERY: "Tasks 1-3 + one 2-min demo",
}


PAPER_OUTCOME = {
    LOAD: "repeated",
    CORRIDOR: "repeated",
    UNLOAD: "repeated",
    DELIVERY: "frequent mistakes",
}


@dataclass(frozen=True)
class Scale:
    """How big a run of ``psl-gym reproduce`` is."""

    demonstrations: dict[str, int]  # teacher demonstrations per task and set (Task 4: its own)
    rollouts: int  # test layouts per set of the benchmark section (Table 1: set 0's)
    demonstration_sets: int  # independent demonstration sets per task, Table 1's (set 0) included
    curve_multiples: tuple[float, ...]  # learning curve: demonstrations as multiples of the above
    curve_sets: int  # demonstration sets per point of the curve
    curve_rollouts: int  # test layouts per set and point
    bc: bool  # behaviour cloning beside PSL where Stable-Baselines3 is installed
    # the coaching section: at these defaults (PAPER_SCALE) about 5.3 min on 2 idle cores
    coaching_runs: int = 10  # independent runs (demonstration sets) of the coaching section
    coaching_episodes: tuple[int, ...] = (5, 10, 20)  # coaching episodes K at each point
    coaching_rollouts: int = 10  # test layouts per run and point
    coaching_paper_point: bool = True  # demonstrations only at the paper's minutes too


# The paper's minutes of demonstration (its Table 1 training events), not its counts: the
# teacher's demonstrations are shorter than the paper's (Task 1 about 12 s, Task 3 about 11.5 s,
# a Task 2 lap about 28 s), so 13, 19 and 24 of them make about its 2.6, 8.7 and 4.6 min (2.6,
# 8.9 and 4.4-5.2 min on the demonstration seeds of sets 0-2: docs/experiments.md). Task 4:
# its one demonstration of the whole task, beside the three sub-tasks' (training_demonstrations).
PAPER_SCALE = Scale(
    demonstrations={LOAD: 13, CORRIDOR: 19, UNLOAD: 24, DELIVERY: 1},
    rollouts=20,
    demonstration_sets=3,  # the full protocol (psl-gym benchmark) has 10 sets of 40
    curve_multiples=(0.0, 0.5, 1.0, 2.0),  # 0: a single demonstration
    curve_sets=2,
    curve_rollouts=10,
    bc=True,
)


QUICK_SCALE = Scale(
    demonstrations={LOAD: 2, CORRIDOR: 1, UNLOAD: 2, DELIVERY: 1},
    rollouts=2,
    demonstration_sets=2,
    curve_multiples=(0.0, 2.0),
    curve_sets=1,
    curve_rollouts=2,
    bc=False,
    coaching_runs=1,
    coaching_episodes=(1,),
    coaching_rollouts=1,
    coaching_paper_point=False,
)


def task_stem(env_id: str) -> str:
    """``KheperaLoad-v0`` -> ``load``: the stem of a task's files and dataset ids."""
    return env_id.removeprefix("Khepera").split("-")[0].lower()


def training_sets(datasets: dict[str, str]) -> dict[str, list[str]]:
    """Dataset ids each task's agent learns from (``env_id -> dataset id`` of each task's own
    demonstrations): its own; Task 4 every task's (:func:`training_tasks`)."""
    return {
        env_id: [datasets[task] for task in training_tasks(env_id) if task in datasets]
        for env_id in datasets
    }


# ------------------------------------------------------------------ the benchmark's seeds
# Three disjoint seed ranges per run: demonstrations; development layouts, where every rule and
# parameter is tuned (scripts/ use these); test layouts, which give the reported figures and on
# which nothing is tuned. Task k (its index in TASKS), set j, episode i of a range gets
# range start + k * TASK_STRIDE + j * SET_STRIDE + i. ``--seed S`` moves every range by
# S * RUN_STRIDE, so independent runs draw independent seeds. docs/benchmark.md says why.
SEED_RANGES = {"demonstrations": 0, "development": 500_000, "test": 1_000_000}
TASK_STRIDE = 100_000
SET_STRIDE = 1_000
RUN_STRIDE = 1_500_000
MAX_SETS = TASK_STRIDE // SET_STRIDE  # 100
MAX_PER_SET = SET_STRIDE  # demonstrations or rollouts of one set
COACHING_SEEDS_FROM = 500  # coaching episodes: demonstration seeds of a set from here on
MAX_RUN_SEED = (2**32 - 1) // RUN_STRIDE - 1  # numpy's legacy seeding takes no more than 2**32 - 1
BENCHMARK_SETS = 10  # independent demonstration sets per task
BENCHMARK_ROLLOUTS = 40  # test layouts per set


def check_run_seed(seed: int) -> int:
    """A run's seed, 0..MAX_RUN_SEED (a ``ValueError`` otherwise)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_RUN_SEED:
        raise ValueError(f"a run's seed is a whole number from 0 to {MAX_RUN_SEED}, got {seed!r}")
    return seed


def _seeds(kind: str, env_id: str, set_index: int, count: int, run_seed: int) -> range:
    if kind not in SEED_RANGES:
        raise ValueError(f"no seed range {kind!r}: one of {sorted(SEED_RANGES)}")
    if not 0 <= set_index < MAX_SETS or not 0 <= count <= MAX_PER_SET:
        raise ValueError(f"at most {MAX_SETS} sets of {MAX_PER_SET} seeds, got set {set_index}")
    start = (
        check_run_seed(run_seed) * RUN_STRIDE
        + SEED_RANGES[kind]
        + TASKS.index(env_id) * TASK_STRIDE
        + set_index * SET_STRIDE
    )
    return range(start, start + count)


def demonstration_seeds(env_id: str, set_index: int, count: int, run_seed: int = 0) -> range:
    """The seeds of demonstration set ``set_index`` of a task."""
    return _seeds("demonstrations", env_id, set_index, count, run_seed)


def coaching_seeds(env_id: str, set_index: int, count: int, run_seed: int = 0) -> range:
    """The seeds of coaching episodes for set ``set_index``: its demonstration seeds from
    ``COACHING_SEEDS_FROM`` on, past any demonstration used, on no development or test layout."""
    seeds = demonstration_seeds(env_id, set_index, COACHING_SEEDS_FROM + count, run_seed)
    return seeds[COACHING_SEEDS_FROM:]


def layout_seeds(
    env_id: str, set_index: int, count: int, run_seed: int = 0, kind: str = "test"
) -> range:
    """The layouts set ``set_index`` of a task is evaluated on: ``"test"`` or ``"development"``."""
    if kind == "demonstrations":
        raise ValueError("evaluation layouts are 'test' or 'development', never demonstrations")
    return _seeds(kind, env_id, set_index, count, run_seed)


def training_tasks(env_id: str) -> tuple[str, ...]:
    """The tasks whose demonstrations an agent of ``env_id`` learns from: its own; Task 4 the
    three sub-tasks' and its own, as in the paper (Sect. 4.2)."""
    return TASKS if env_id == DELIVERY else (env_id,)


def training_demonstrations(env_id: str, scale: Scale = PAPER_SCALE) -> list[tuple[str, int]]:
    """(task, demonstrations) an agent of ``env_id`` learns from (:func:`training_tasks`)."""
    return [(task, scale.demonstrations[task]) for task in training_tasks(env_id)]


def seed_ranges(run_seed: int = 0) -> dict[str, list[int]]:
    """Each named range of a run as ``[first, last]``."""
    base = check_run_seed(run_seed) * RUN_STRIDE
    return {
        kind: [base + start, base + start + len(TASKS) * TASK_STRIDE - 1]
        for kind, start in SEED_RANGES.items()
    }
