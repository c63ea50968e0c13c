"""The relocalising greedy base (agents.greedy ``relocalise``, agents.residual
``greedy_relocalise``) and its lost signal (grr_env.observation.wall_mismatch)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import grr_env  # noqa: F401
from agents.greedy import GreedyExplorer
from agents.residual import (
    BASE_KEY,
    BASE_POLICIES,
    RELOCALISE_THRESHOLDS,
    GreedyResidual,
    residual_wrapper,
)
from grr_env.observation import wall_mismatch

RING = {"observation": "egocentric", "egocentric": {"n_proximity": 16}, "max_steps": 200}


def _env(config: dict | None = None, **kw: object) -> gym.Env:
    return gym.make("GRRSlam-v0", world="random", n_particles=10, config=config or RING, **kw)


def test_wall_mismatch_is_zero_on_a_right_estimate_and_grows_with_its_error() -> None:
    env = _env()
    obs, _ = env.reset(seed=3)
    # at the start the estimate is the true pose: the two sets of ranges agree
    assert wall_mismatch(obs, 2.0) == pytest.approx(0.0, abs=1e-5)
    # the same function on hand-made ranges: mean |min(est, r_p) - ring|
    fake = {"wall_ranges": np.array([0.5, 3.0, 1.0]), "proximity": np.array([0.7, 2.0, 0.0])}
    assert wall_mismatch(fake, 2.0) == pytest.approx((0.2 + 0.0 + 1.0) / 3)
    with pytest.raises(ValueError, match="ring rays"):
        wall_mismatch({"wall_ranges": np.ones(3), "proximity": np.ones(4)}, 2.0)
    with pytest.raises(ValueError, match="proximity"):
        wall_mismatch({"wall_ranges": np.ones(3)}, 2.0)
    # once the estimate has drifted, the signal is no longer zero
    sig = []
    for _ in range(150):
        obs, _, term, trunc, _ = env.step(np.array([1.0, 0.3], dtype=np.float32))
        sig.append(wall_mismatch(obs, 2.0))
        if term or trunc:
            break
    assert max(sig) > 0.0


def test_greedy_relocalise_with_no_signal_is_the_greedy_explorer() -> None:
    """The relocalising base acts as greedy while the lost signal stays below ``on``: same
    actions step for step on an episode whose estimate holds (the signal is checked)."""
    a = GreedyResidual(_env(), scale=0.5)
    b = GreedyResidual(_env(), scale=0.5, relocalise=True)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    on = RELOCALISE_THRESHOLDS[0]
    for _ in range(120):
        assert wall_mismatch(ob, 2.0) < on  # this episode's estimate holds for these steps
        np.testing.assert_array_equal(oa[BASE_KEY], ob[BASE_KEY])
        oa, _, ta, ra, _ = a.step(np.zeros(2, dtype=np.float32))
        ob, _, tb, rb, _ = b.step(np.zeros(2, dtype=np.float32))
        assert (ta, ra) == (tb, rb)
        if ta or ra:
            break


def test_explorer_plans_a_relocalisation_on_a_lost_spell_once() -> None:
    """A lost signal above ``on`` sends the explorer to a landmark mapped before the signal was
    last below ``off``; one target per spell; a signal below ``off`` ends the spell."""
    env = gym.make("GRRSlam-v0", world="paper", n_particles=10, config={"max_steps": 300})
    obs, _ = env.reset(seed=11)
    ex = GreedyExplorer.from_env(env, relocalise=(0.3, 0.1))
    start = True
    for _ in range(150):  # map some landmarks with a good estimate (signal 0)
        act, _ = ex.predict(obs, episode_start=np.array([start]), wall_mismatch=np.zeros(1))
        start = False
        obs, _, term, trunc, _ = env.step(act)
        assert not (term or trunc)
    st = ex._states[0]
    assert st.first_seen is not None and np.count_nonzero(st.first_seen >= 0) >= 2
    assert st.relocalisations == 0 and not st.lost
    ex.predict(obs, wall_mismatch=np.array([0.5]))  # a lost spell starts
    assert st.lost and st.relocalisations == 1 and st.revisit and st.target is not None
    target = st.target
    # the target is a free cell near a landmark first mapped before the spell
    grid = ex._grid(0)
    pose = np.asarray(obs["pose"], dtype=np.float64)
    rel = np.asarray(obs["landmarks"], dtype=np.float64).reshape(-1, 2)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xy = pose[:2] + np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], 1)
    old = np.flatnonzero((st.first_seen >= 0) & (st.first_seen < st.last_good))
    d = np.hypot(*(xy[old] - grid.centres[target]).T)
    assert d.min() <= 2.0 + 1e-9
    ex.predict(obs, wall_mismatch=np.array([0.6]))  # the same spell: no new target
    assert st.relocalisations == 1
    ex.predict(obs, wall_mismatch=np.array([0.05]))  # the spell ends
    assert not st.lost
    ex.predict(obs, wall_mismatch=np.array([0.5]))  # a new spell, a new target
    assert st.relocalisations == 2


def test_relocalise_arguments_are_checked() -> None:
    env = _env(config={"max_steps": 50})
    env.reset(seed=0)
    for bad in ((0.1, 0.3), (0.3, -0.1), (math.nan, 0.1), (0.3,), "x"):
        with pytest.raises(ValueError, match="relocalise"):
            GreedyExplorer.from_env(env, relocalise=bad)  # type: ignore[arg-type]
    ex = GreedyExplorer.from_env(env, relocalise=(0.3, 0.1))
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="wall_mismatch"):
        ex.predict(obs, wall_mismatch=np.array([np.nan]))
    with pytest.raises(ValueError, match="wall_mismatch"):
        ex.predict(obs, wall_mismatch=np.zeros(2))
    # the wrapper needs the ring, with as many rays as the wall rays
    with pytest.raises(ValueError, match="proximity ring"):
        GreedyResidual(_env(config={"observation": "egocentric"}), relocalise=True)
    with pytest.raises(ValueError, match="ring rays"):
        GreedyResidual(
            _env(config={"observation": "egocentric", "egocentric": {"n_proximity": 8}}),
            relocalise=True,
        )


def test_greedy_relocalise_is_a_base_policy_of_the_cli_and_the_wrapper() -> None:
    assert BASE_POLICIES == ("greedy", "greedy_relocalise")  # the CLI's --base-policy choices
    w = residual_wrapper("greedy_relocalise", 0.5)(_env())
    assert isinstance(w, GreedyResidual) and w.explorer_kwargs["relocalise"] == (0.3, 0.1)
    w0 = residual_wrapper("greedy", 0.5)(_env())
    assert "relocalise" not in w0.explorer_kwargs


def test_one_seed_one_relocalising_episode() -> None:
    """Reproducible: the relocalising base gives the same episode twice from one seed, and on
    a lost-prone seed it plans at least one relocalisation within the episode."""

    def run() -> tuple[list[float], int]:
        env = GreedyResidual(_env(config={**RING, "max_steps": 400}), relocalise=True)
        env.reset(seed=900001)
        errs = []
        done = False
        while not done:
            _, _, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
            errs.append(float(info["pose_error"]))
            done = term or trunc
        assert env._explorer is not None
        return errs, env._explorer._states[0].relocalisations

    a, b = run(), run()
    assert a == b
    assert a[1] >= 1
