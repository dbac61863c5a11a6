"""Evaluation of a policy on an env: rollouts summarised (success, phases, collisions, the
fallbacks of PSL, help needed: stuck, or asked for), and trajectory plots of a demonstration
beside a repetition.

A rollout in which the robot stays within 20 mm and 20 degrees of one pose for 10 s without
completing the task is stuck (the paper's "needed help") and ends there, as a person would
step in. An env without a pose (``KheperaSerial-v0`` without odometry) is never taken for stuck.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from psl_gym.agents.loading import make_env_and_policy
from psl_gym.data.episodes import BeforeEpisode
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.envs.world.geometry import angle_difference
from psl_gym.errors import InputError
from psl_gym.fileio import atomic_output

# Paths by context: neither the start's green nor the end's red.
CONTEXT_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:cyan", "tab:olive", "tab:pink")
STUCK_AFTER_S = 10.0  # longer than any wait of the tasks (loading takes a few seconds)
STUCK_MOVE_MM = 20.0
STUCK_TURN_RAD = math.radians(20.0)


class StuckDetector:
    """Says when the pose has not left a 20 mm / 20 deg neighbourhood for ``after_s`` seconds."""

    def __init__(self, after_s: float = STUCK_AFTER_S) -> None:
        self.after_stages = max(1, round(after_s / STAGE_DURATION_S))
        self.anchor: tuple[float, float, float] | None = None
        self.stages_still = 0
        self.stuck = False

    def update(self, info: dict) -> bool:
        x_mm, y_mm, heading = (float(v) for v in info["pose"])
        if not math.isfinite(x_mm + y_mm + heading):  # the real robot without odometry: NaNs
            return self.stuck  # no pose, no telling: never stopped for standing still
        if self.anchor is None:  # the first step's pose: the robot has had one stage to move
            self.anchor, self.stages_still = (x_mm, y_mm, heading), 1
        elif _moved(self.anchor, (x_mm, y_mm, heading)):
            self.anchor, self.stages_still = (x_mm, y_mm, heading), 0
        else:
            self.stages_still += 1
        self.stuck = self.stuck or (
            self.stages_still >= self.after_stages and not info.get("is_success", False)
        )
        return self.stuck


class HelpWatcher:
    """Where an agent asked for help (``help_requests``, PSL agents with a ``help_threshold``):
    the phase of each request, from the step the agent asked in."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.count = getattr(agent, "help_requests", None)
        self.phases: list[str] = []
        self.phase: str | None = None  # the phase the last step left the robot in

    def update(self, info: dict) -> bool:
        """For ``run_episode``'s ``stop`` (never stops)."""
        count = getattr(self.agent, "help_requests", None)
        if self.count is not None and count is not None and count > self.count:
            # it asked before this step, from what the step before showed
            self.phases += [str(self.phase or info.get("phase"))] * (count - self.count)
        self.count, self.phase = count, info.get("phase")
        return False


class ContextRecorder:
    """The policy as it is, recording per stage the context a two-layer agent acted in
    (``state[0].active``, by name); for any other policy it records nothing."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.names: list[str] = []
        self._contexts = getattr(agent, "contexts", None)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, **kwargs: Any
    ) -> tuple[Any, Any]:
        action, state = self.agent.predict(
            observation, state=state, episode_start=episode_start, **kwargs
        )
        if self._contexts is not None and state:
            self.names.append(self._contexts[state[0].active])
        return action, state

    def take(self) -> list[str] | None:
        """The stages' contexts since the last call (None: not a context agent)."""
        names, self.names = self.names, []
        return names if self._contexts is not None else None

    def __getattr__(self, name: str) -> Any:  # reset, no_match_count, ... of the agent
        return getattr(self.agent, name)


def _moved(a: tuple[float, float, float], b: tuple[float, float, float]) -> bool:
    turn = abs(angle_difference(b[2], a[2]))
    return math.hypot(b[0] - a[0], b[1] - a[1]) > STUCK_MOVE_MM or turn > STUCK_TURN_RAD


def _episode_summary(
    recorder: Any, seed: int, no_match: int | None, stuck: bool, contexts: list[str] | None = None
) -> dict:
    infos = recorder.infos
    phases = [str(info.get("phase")) for info in infos]
    collisions = [bool(info.get("collision", False)) for info in infos]
    onsets = sum(
        1 for before, now in zip(collisions, collisions[1:], strict=False) if now and not before
    )
    return {
        "seed": seed,
        "success": any(bool(info.get("is_success", False)) for info in infos),
        "steps": len(recorder),
        "phases": list(dict.fromkeys(phases)),  # each phase once, in the order reached
        "final_phase": phases[-1],
        "collisions": onsets + int(collisions[0]),
        "no_match": no_match,
        "stuck": stuck,
        "poses": [[float(v) for v in info["pose"]] for info in infos if "pose" in info],
        "contexts": contexts,  # a two-layer agent's active context per step, else None
    }


def evaluate_policy_on_env(
    env_id: str,
    policy: Any,
    episodes: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    *,
    stuck_after_s: float = STUCK_AFTER_S,
    progress: bool = False,
    any_env: bool = False,
    before_episode: BeforeEpisode | None = None,
) -> dict[str, Any]:
    """Play ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) and summarise them.

    ``policy``: anything ``recording.make_policy`` takes (``"teacher"``, an agent file, a
    factory ``policy(env)``, an object with SB3's ``predict``). The result
    holds ``env_id``, ``episodes``, ``success_rate``, ``stuck_episodes``, ``no_match_events``,
    ``collisions``, ``mean_steps``, ``phases_reached`` (phase -> episodes that reached it) and
    ``per_episode`` (each with its ``poses``, for trajectory plots, and for a two-layer agent
    ``contexts``: the active context of every step; else None). ``any_env``: run an agent
    on an env it was not trained on (``loading.check_agent_env``). ``before_episode(env,
    index, check)`` runs before each episode's reset (the real robot: a person places it).
    """
    from tqdm import tqdm

    from psl_gym.data.episodes import run_episode

    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {episodes}")
    if not 0 < stuck_after_s < math.inf:  # also refuses NaN
        raise InputError(
            f"--stuck-after must be a positive, finite number of seconds, got {stuck_after_s}"
        )
    env, agent = make_env_and_policy(env_id, policy, env_kwargs or {}, any_env=any_env)
    label = policy if isinstance(policy, str) else type(agent).__name__
    watched = ContextRecorder(agent)
    results = []
    try:
        for index in tqdm(range(episodes), desc=env_id, unit="episode", disable=not progress):
            detector = StuckDetector(stuck_after_s)
            before = getattr(agent, "no_match_count", None)  # PSL agents count fallbacks
            helps = HelpWatcher(agent)
            if before_episode is not None:
                before_episode(env, index, lambda: None)  # Ctrl-C raises where it comes
            recorder = run_episode(
                env,
                watched,
                seed=seed + index,
                deterministic=True,
                stop=lambda info, h=helps, d=detector: h.update(info) or d.update(info),
            )
            no_match = None if before is None else agent.no_match_count - before
            result = _episode_summary(
                recorder, seed + index, no_match, detector.stuck, watched.take()
            )
            result["help_phases"] = helps.phases
            results.append(result)
    finally:
        env.close()
    phases_reached: dict[str, int] = {}
    for result in results:
        for phase in result["phases"]:
            phases_reached[phase] = phases_reached.get(phase, 0) + 1
    no_matches = [r["no_match"] for r in results if r["no_match"] is not None]
    help_phases: dict[str, int] = {}
    for result in results:
        for phase in result["help_phases"]:
            help_phases[phase] = help_phases.get(phase, 0) + 1
    return {
        "env_id": env_id,
        "agent": label,
        "episodes": episodes,
        "seed": seed,
        "success_rate": sum(r["success"] for r in results) / episodes,
        "successes": sum(r["success"] for r in results),
        "stuck_episodes": sum(r["stuck"] for r in results),
        "no_match_events": sum(no_matches) if no_matches else None,
        "collisions": sum(r["collisions"] for r in results),
        "episodes_with_collisions": sum(r["collisions"] > 0 for r in results),
        "mean_steps": float(np.mean([r["steps"] for r in results])),
        "phases_reached": phases_reached,
        "help_requests": sum(help_phases.values()),
        "help_episodes": sum(bool(r["help_phases"]) for r in results),
        "help_phases": help_phases,
        "per_episode": results,
    }


# ------------------------------------------------------------------ trajectory plots


def plot_trajectories(
    panels: Sequence[tuple], path: str | os.PathLike, *, title: str | None = None
) -> Path:
    """Save a PNG with one panel per ``(label, poses (T, 3) mm, layout or None)``, side by side;
    a fourth item, a context name per step (``T - 1`` of them), colours the path by context,
    the same colour for a context in every panel, with a legend naming them.

    A ``layout`` (e.g. ``env.unwrapped.layout``) is drawn from its ``walls`` (boxes with
    ``x_min, y_min, x_max, y_max``, mm) and ``cylinders`` (centres, mm) where it has them.
    """
    from psl_gym.experiments.plotting import require_matplotlib

    Figure = require_matplotlib()  # noqa: N806  (the class, named as matplotlib names it)
    from matplotlib.patches import Circle, Rectangle

    from psl_gym.envs.world.layouts import CYLINDER_RADIUS_MM

    figure = Figure(figsize=(4.5 * len(panels), 4.5), layout="constrained")
    axes = figure.subplots(1, len(panels), squeeze=False)[0]
    named = [name for panel in panels if len(panel) > 3 and panel[3] for name in panel[3]]
    colours = {
        name: CONTEXT_COLOURS[index % len(CONTEXT_COLOURS)]
        for index, name in enumerate(dict.fromkeys(named))
    }
    for ax, (label, poses, layout, *rest) in zip(axes, panels, strict=True):
        contexts = rest[0] if rest else None
        for wall in getattr(layout, "walls", ()):
            width, height = wall.x_max - wall.x_min, wall.y_max - wall.y_min
            ax.add_patch(Rectangle((wall.x_min, wall.y_min), width, height, color="0.6"))
        for centre in getattr(layout, "cylinders", ()):
            ax.add_patch(Circle(centre, CYLINDER_RADIUS_MM, color="tab:brown", alpha=0.6))
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(poses) and contexts:
            _plot_by_context(ax, poses, list(contexts)[: len(poses) - 1], colours)
        elif len(poses):
            ax.plot(poses[:, 0], poses[:, 1], color="tab:blue", linewidth=1.2)
        if len(poses):
            ax.plot(*poses[0, :2], "o", color="tab:green", label="start")
            ax.plot(*poses[-1, :2], "s", color="tab:red", label="end")
        ax.set_title(label)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        if contexts or ax is axes[0]:
            ax.legend(loc="best", fontsize="small")
    if title:
        figure.suptitle(title)
    path = Path(path)
    with atomic_output(path) as stream:  # only a regular file, replaced once complete
        figure.savefig(stream, format="png", dpi=110)
    return path


def _plot_by_context(ax: Any, poses: np.ndarray, contexts: list[str], colours: dict) -> None:
    """The path from pose k to pose k + 1 in the colour of step k's context, one legend entry
    per context."""
    shown: set[str] = set()
    start = 0
    for end in range(1, len(contexts) + 1):
        if end < len(contexts) and contexts[end] == contexts[start]:
            continue
        name = contexts[start]
        ax.plot(
            poses[start : end + 1, 0],
            poses[start : end + 1, 1],
            color=colours[name],
            linewidth=1.6,
            label=None if name in shown else name,
        )
        shown.add(name)
        start = end


def plot_demonstration_and_repetition(
    dataset_id: str,
    policy: Any,
    path: str | os.PathLike,
    *,
    env_id: str,
    episode: int = 0,
    seed: int = 1000,
    env_kwargs: dict[str, Any] | None = None,
    any_env: bool = False,
) -> Path:
    """Plot a demonstration (episode ``episode`` of the dataset) beside a repetition by ``policy``
    on ``env_id`` with ``seed`` (an unseen layout); returns the PNG's path. For a two-layer agent
    both paths are coloured by context: the repetition's by the context that acted, the
    demonstration's by the context the agent recognizes in it.

    The env is the one named here (the command line's ENV_ID), never the one the dataset names:
    making an env from a file's id would import whatever module it names. A dataset recorded on
    another env is refused before anything is made.
    """
    from psl_gym.data.datasets import (
        READ_ERRORS,
        check_dataset_env,
        check_dataset_env_id,
        load_dataset,
    )
    from psl_gym.data.episodes import run_episode

    dataset = load_dataset(dataset_id)
    check_dataset_env_id(dataset, env_id)
    if not 0 <= episode < dataset.total_episodes:
        raise InputError(f"dataset {dataset_id!r} has no episode {episode}")
    try:
        demo = dataset[episode]
    except READ_ERRORS as exc:  # a damaged episode: a clear error, as for training
        raise InputError(f"dataset {dataset_id!r} has a damaged episode {episode}: {exc}") from None
    if "pose" not in (demo.infos or {}):
        raise InputError(f"dataset {dataset_id!r} has no recorded poses to plot")
    env, policy = make_env_and_policy(env_id, policy, env_kwargs or {}, any_env=any_env)
    try:
        check_dataset_env(dataset, env)
        demo_seed = next(iter(dataset.storage.get_episode_metadata([episode]))).get("seed")
        env.reset(seed=demo_seed)
        demo_layout = getattr(env.unwrapped, "layout", None)
        watched = ContextRecorder(policy)
        repetition = run_episode(env, watched, seed=seed, deterministic=True)
        repetition_layout = getattr(env.unwrapped, "layout", None)
    finally:
        env.close()
    summary = _episode_summary(repetition, seed, None, False, watched.take())
    outcome = "success" if summary["success"] else f"failed in {summary['final_phase']}"
    demo_label, demo_contexts = f"demonstration (seed {demo_seed})", None
    if summary["contexts"] is not None:  # a two-layer agent: the demonstration as it sees it
        from psl_gym.agents.psl_agent import demonstration_events
        from psl_gym.data.datasets import load_demonstrations

        events = demonstration_events(load_demonstrations([dataset_id]), policy.encoder)
        labels = policy.recognize(events[episode])
        demo_label += ", as recognized"
        demo_contexts = [policy.contexts[label] for label in labels[1:]]
    return plot_trajectories(
        [
            (demo_label, demo.infos["pose"], demo_layout, demo_contexts),
            (
                f"repetition (seed {seed}): {outcome}",
                summary["poses"],
                repetition_layout,
                summary["contexts"],
            ),
        ],
        path,
        title=env_id,
    )
