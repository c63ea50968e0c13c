"""Registration of the Gymnasium environment ``GRRSlam-v0``.

:func:`register_envs` runs when :mod:`grr_env` is imported, so ``gym.make("GRRSlam-v0")`` works
after ``import grr_env`` and ``gym.make("grr_env:GRRSlam-v0")`` works without it (Gymnasium
imports the module named before the colon). Registering is idempotent: importing twice, or in a
sub-process of a vector env, never re-registers or warns.

The entry point is a string (``"grr_env.env:GRRSlamEnv"``), so registering imports neither the
filters nor the simulator; they load on the first ``gym.make``.
"""

from __future__ import annotations

import gymnasium

#: The environment id.
ENV_ID: str = "GRRSlam-v0"
#: Where :func:`gymnasium.make` finds the class.
ENTRY_POINT: str = "grr_env.env:GRRSlamEnv"


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium unless it is already registered.

    The env truncates its own episodes (``config["max_steps"]``, about one lap of the route by
    default), so no ``TimeLimit`` is registered; ``gym.make(..., max_episode_steps=K)`` still adds
    one when wanted.
    """
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point=ENTRY_POINT,
        nondeterministic=False,
        order_enforce=True,
        disable_env_checker=False,
    )
