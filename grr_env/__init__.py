"""grr-slam Gymnasium environment, worlds, simulation, comparison harness and CLI.

Importing the package registers ``GRRSlam-v0`` (see :mod:`grr_env.registration`)::

    import gymnasium as gym
    import grr_env

    env = gym.make("GRRSlam-v0", filter="fastslam2", resampler="grr", n_particles=50)

Re-exported here: :func:`load_world` and :class:`Trace` (imported with the package),
:class:`GRRSlamEnv` and :func:`default_config` (imported on first access, so that the CLI and the
study do not pay for the env's imports). The simulation is ``grr_env.simulate.simulate``: the
function is deliberately *not* re-exported as ``grr_env.simulate``, which would shadow its module
(``import grr_env.simulate as sim`` would then give the function).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from grr_env.registration import ENV_ID, register_envs
from grr_env.trace import Trace
from grr_env.world import load_world

if TYPE_CHECKING:
    from grr_env.env import GRRSlamEnv, default_config

__all__ = [
    "ENV_ID",
    "GRRSlamEnv",
    "Trace",
    "default_config",
    "load_world",
    "register_envs",
]

_LAZY: dict[str, str] = {
    "GRRSlamEnv": "grr_env.env",
    "default_config": "grr_env.env",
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
