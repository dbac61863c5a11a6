"""The simulated Khepera II world (no gymnasium): robot, IR, arena layouts, teacher's hands."""

from psl_gym.envs.world.layouts import LAYOUTS, Layout, Wall
from psl_gym.envs.world.world import World

__all__ = ["LAYOUTS", "Layout", "Wall", "World"]
