"""Gymnasium registration of every psl-gym environment (idempotent)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from psl_gym.errors import InputError

# (id, entry point, max_episode_steps at 10 Hz, extra register kwargs)
ENV_SPECS: list[tuple[str, str, int | None, dict]] = [
    ("KheperaLoad-v0", "psl_gym.envs.load:KheperaLoadEnv", 600, {}),  # Task 1, 60 s
    ("KheperaCorridor-v0", "psl_gym.envs.corridor:KheperaCorridorEnv", 1200, {}),  # Task 2, 2 min
    ("KheperaUnload-v0", "psl_gym.envs.unload:KheperaUnloadEnv", 600, {}),  # Task 3, 60 s
    ("KheperaDelivery-v0", "psl_gym.envs.delivery:KheperaDeliveryEnv", 1800, {}),  # Task 4, 3 min
    # The real robot: a generous 5 min limit so evaluate/teleop episodes end (override freely).
    (
        "KheperaSerial-v0",
        "psl_gym.envs.hardware.serial_env:KheperaSerialEnv",
        3000,
        {"nondeterministic": True},
    ),
]


def register_envs() -> None:
    """Register every psl-gym id that is not registered yet."""
    for env_id, entry_point, max_steps, extra in ENV_SPECS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps, **extra)


def make_env(env_id: str, **env_kwargs: Any) -> Any:
    """``gym.make(env_id, **env_kwargs)`` with psl-gym's envs registered and clear errors."""
    register_envs()
    try:
        return gym.make(env_id, **env_kwargs)
    except (gym.error.Error, ModuleNotFoundError) as exc:  # "module:Env-v0" with no module
        raise InputError(f"unknown env id {env_id!r} ({exc})") from None
    except (TypeError, ValueError) as exc:
        # gymnasium re-raises the env's error with the kwargs appended; they are said here once
        reason = str(exc).split(" was raised from the environment creator")[0]
        given = ", ".join(f"{key}={value!r}" for key, value in env_kwargs.items())
        raise InputError(
            f"cannot make {env_id} with {given or 'no env kwargs'}: {reason}"
        ) from None
