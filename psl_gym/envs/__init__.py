"""Simulated Khepera II environments for the paper's Tasks 1-4, and the real robot."""

from psl_gym.envs.registration import register_envs

__all__ = ["register_envs"]
