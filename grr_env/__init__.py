"""grr-slam Gymnasium environment, worlds, simulation, comparison harness and CLI.

Importing the package registers ``GRRSlam-v0`` (see :mod:`grr_env.registration`)::

    import gymnasium as gym
    import grr_env

    env = gym.make("GRRSlam-v0", filter="fastslam2", resampler="grr", n_particles=50)

The names below are re-exported lazily (on first attribute access), so ``import grr_env`` stays
cheap and never imports the filters or matplotlib by itself.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from grr_env.registration import ENV_ID, register_envs

if TYPE_CHECKING:
    from grr_env.env import GRRSlamEnv, default_config
    from grr_env.simulate import simulate
    from grr_env.trace import Trace
    from grr_env.world import load_world

__all__ = [
    "ENV_ID",
    "GRRSlamEnv",
    "Trace",
    "default_config",
    "load_world",
    "register_envs",
    "simulate",
]

_LAZY: dict[str, str] = {
    "GRRSlamEnv": "grr_env.env",
    "default_config": "grr_env.env",
    "simulate": "grr_env.simulate",
    "Trace": "grr_env.trace",
    "load_world": "grr_env.world",
}

register_envs()


def __getattr__(name: str) -> Any:
    """Import the lazily re-exported names on first access."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'grr_env' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
