"""Registration of the Gymnasium environment ``GRRSlam-v0``.

:func:`register_envs` runs when :mod:`grr_env` is imported, so ``gym.make("GRRSlam-v0")`` works
after ``import grr_env`` and ``gym.make("grr_env:GRRSlam-v0")`` works without it (Gymnasium
imports the module named before the colon). Registering is idempotent: importing twice, or in a
sub-process of a vector env, never re-registers or warns.

The entry points are strings (``"grr_env.env:GRRSlamEnv"``, and the native vector env
``"grr_env.vector_env:GRRSlamVectorEnv"`` for :func:`gymnasium.make_vec`), so registering
imports neither the filters nor the simulator; they load on the first ``gym.make``.
"""

from __future__ import annotations

import gymnasium

#: The environment id.
ENV_ID: str = "GRRSlam-v0"
#: Where :func:`gymnasium.make` finds the class.
ENTRY_POINT: str = "grr_env.env:GRRSlamEnv"
#: Where :func:`gymnasium.make_vec` finds the native vector env
#: (``vectorization_mode="vector_entry_point"``, the default once one is registered).
VECTOR_ENTRY_POINT: str = "grr_env.vector_env:GRRSlamVectorEnv"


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
        vector_entry_point=VECTOR_ENTRY_POINT,
        nondeterministic=False,
        order_enforce=True,
        disable_env_checker=False,
    )
