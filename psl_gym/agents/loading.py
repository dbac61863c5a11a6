"""From a name to a policy: ``"teacher"``, an agent file, a factory or a policy object.

An agent records the envs it learned on (``env_ids``); :func:`make_env_and_policy` refuses to run
it on another of psl-gym's simulated tasks, where it would fail without saying why (a Task 1
agent in Task 2's corridor). Allowed beside its own envs: ``KheperaSerial-v0`` (the real robot
the simulated tasks stand for) and envs outside psl-gym (a user's own arena), as long as their
observation and action spaces are the agent's. ``any_env=True`` (``--any-env``) allows every
env, for deliberate transfer experiments.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from psl_gym.agents.contexts import CONTEXT_FILE_FORMAT, ContextAgent
from psl_gym.agents.psl_agent import AGENT_FILE_FORMAT, PSLAgent
from psl_gym.envs.registration import ENV_SPECS, make_env
from psl_gym.errors import FileFormatError, InputError
from psl_gym.fileio import load_json

TEACHER = "teacher"
REAL_ROBOT_ENV_ID = "KheperaSerial-v0"
SIMULATED_ENV_IDS = frozenset(env_id for env_id, *_ in ENV_SPECS if env_id != REAL_ROBOT_ENV_ID)


def load_agent(path: str | os.PathLike) -> Any:
    """Load a policy file: a PSL agent, a context agent (``psl_gym.agents.contexts``), else a
    baseline (``psl_gym.agents.baseline``). A JSON file is read once, whichever it is.

    Raises ``FileFormatError`` naming the file when it is neither.
    """
    try:
        document = load_json(path)
    except FileFormatError:
        if not Path(path).is_file():
            raise
        document = None  # no JSON: the PSL reader says why, a baseline loader may take it
    format_name = document.get("format") if isinstance(document, dict) else None
    if format_name == CONTEXT_FILE_FORMAT:
        return ContextAgent.load(path, document)
    try:
        return PSLAgent.load(path, document)
    except FileFormatError as psl_error:
        if format_name == AGENT_FILE_FORMAT:
            raise  # a PSL agent's file, damaged or of another version
        try:
            from psl_gym.agents.baseline import load_baseline
        except ImportError:
            raise psl_error from None
        try:
            return load_baseline(path, document)
        except Exception as exc:  # any failure of the other loader: report both readings
            raise FileFormatError(
                path, f"neither a PSL agent ({psl_error.problem}) nor a baseline ({exc})"
            ) from None


def make_policy(agent: Any, env: Any) -> Any:
    """The policy that ``agent`` names: ``"teacher"`` (the scripted teacher of ``env``), an agent
    file, a factory called as ``agent(env)`` (e.g. a teacher class), or a policy object (anything
    with SB3's ``predict``), returned as it is."""
    if not isinstance(agent, str):
        return agent(env) if isinstance(agent, type) or not hasattr(agent, "predict") else agent
    if agent == TEACHER:
        from psl_gym.agents.teachers import make_teacher

        try:
            return make_teacher(env)
        except ValueError as exc:  # not one of the Khepera tasks
            raise InputError(str(exc)) from None
    try:
        return load_agent(agent)
    except FileFormatError as exc:
        raise InputError(f"cannot load agent: {exc}") from None


def check_agent_env(agent: Any, env_id: str) -> None:
    """Refuse (``InputError``) a simulated psl-gym env that is not among the agent's
    ``env_ids``; an agent that records none, the real robot and other envs pass."""
    trained_on = list(getattr(agent, "env_ids", None) or ())
    if trained_on and env_id in SIMULATED_ENV_IDS and env_id not in trained_on:
        raise InputError(
            f"the agent was trained on {trained_on}, not on {env_id}; to run it there on purpose "
            "(a transfer experiment) pass --any-env (any_env=True)"
        )


def make_env_and_policy(
    env_id: str, policy: Any, env_kwargs: dict[str, Any], *, any_env: bool = False
) -> tuple[Any, Any]:
    """The env and the policy (anything :func:`make_policy` takes), the env at the agent's
    ``max_speed`` (its actions are fractions of it); ``InputError`` for a mismatch, or for an env
    the agent was not trained on (:func:`check_agent_env`, unless ``any_env``)."""
    if isinstance(policy, str) and policy != TEACHER:
        policy = make_policy(policy, env=None)  # an agent file: its max_speed decides the env's
    kwargs = dict(env_kwargs)
    is_policy = hasattr(policy, "predict") and not isinstance(policy, str | type)
    if is_policy and not any_env:
        check_agent_env(policy, env_id)
    agent_speed = getattr(policy, "max_speed", None) if is_policy else None
    if agent_speed is not None and kwargs.setdefault("max_speed", agent_speed) != agent_speed:
        raise InputError(
            f"the agent was trained at max_speed={agent_speed}, not {kwargs['max_speed']}"
        )
    env = make_env(env_id, **kwargs)
    try:
        policy = make_policy(policy, env)
        for kind in ("observation_space", "action_space"):
            mine, theirs = getattr(policy, kind, None), getattr(env, kind)
            if mine is not None and mine != theirs:
                raise InputError(f"the agent's {kind} {mine} differs from {env_id}'s {theirs}")
    except BaseException:  # e.g. no teacher for this env: the env (a serial port) is closed
        env.close()
        raise
    return env, policy
