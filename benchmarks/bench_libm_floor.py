"""The libm floor of the batched FastSLAM 2.0 step: what its transcendental calls alone cost.

    .venv/bin/python benchmarks/bench_libm_floor.py            # K = 32, the issue-12 scenario
    .venv/bin/python benchmarks/bench_libm_floor.py --k 8 --steps 100

Issue 12 asks for >= 10x a single env's rate at K = 32. The batched step is compiled scalar code
whose results must stay bit for bit those of the single filter and of every recorded reference,
so each particle keeps calling the same libm functions on the same arguments. This script counts
those calls in the same scenario as ``bench_vector_env.py`` (the paper world, FastSLAM 2.0 with
GRR, 50 particles, the autopilot's recorded actions, every sub-env the same actions) and times
each function in a compiled loop on this machine, which gives a lower bound for
``propose_and_fuse`` and the belief moments:

* per particle and observation of a mapped landmark: 2 ``atan2`` and 2 ``sqrt`` (the
  predicted observation at the prior mean for the proposal, and at the sample for the EKF
  update; ``filters.kernels._terms_s``) and 1 ``log`` (the update's likelihood, ``_ekf_s``);
* per particle and observation of a new landmark: ``sin`` and ``cos`` (``_init_s``);
* per particle and step: ``sin`` and ``cos`` (the motion prior, ``_prior_s``), 3 ``sqrt``
  (the 3x3 Cholesky factor, ``_chol3s``) and, in a step with a mapped observation, 2 ``log``
  (the prior and proposal densities, ``_chol3_logpdf_s``); ``sin`` and ``cos`` of the heading
  for the belief's circular mean (``pose_moments``).

Each function's cost is the median over rounds of a loop of 10^6 calls on arguments of the
step's range, summed so nothing is optimised away (the calls are independent, so this is their
throughput, the cheapest they can be). Printed: the call counts per env-step, each function's
ns per call, and the floor in microseconds per env-step beside a single env's measured step
time / 10 (the budget a 10x batch would have for *everything*, env side included).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from bench_vector_env import env_kwargs, record_actions, time_single

from grr_env.env import GRRSlamEnv
from grr_env.vector_env import GRRSlamVectorEnv


@numba.njit(cache=True)
def _atan2(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(a.size):
        s += math.atan2(a[i], b[i])
    return s


@numba.njit(cache=True)
def _sqrt(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(a.size):
        s += math.sqrt(a[i] * a[i] + b[i] * b[i])
    return s


@numba.njit(cache=True)
def _log(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(a.size):
        s += math.log(a[i] * a[i] + b[i] * b[i])
    return s


@numba.njit(cache=True)
def _sincos(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(a.size):
        s += math.sin(a[i]) + math.cos(b[i])
    return s


@numba.njit(cache=True)
def _muladd(a: np.ndarray, b: np.ndarray) -> float:
    s = 0.0
    for i in range(a.size):
        s += a[i] * a[i] + b[i] * b[i]
    return s


def ns_per_call(fn: Callable[[np.ndarray, np.ndarray], float], calls: int, rounds: int,
                base: float, scale: float = 20.0) -> float:
    """Median ns per loop iteration of ``fn`` minus ``base`` (the loop's own cost), on
    arguments uniform in ``[-scale, scale]`` (landmark offsets [m]; angles [rad] with
    ``scale = pi``)."""
    rng = np.random.default_rng(0)
    a = rng.uniform(-scale, scale, 1_000_000)
    b = rng.uniform(-scale, scale, 1_000_000)
    fn(a, b)
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn(a, b)
        times.append(time.perf_counter() - t)
    return float(np.median(times)) / a.size * 1e9 / calls - base


def count_calls(args: argparse.Namespace) -> dict[str, float]:
    """Mean observations of mapped and of new landmarks, and steps with a mapped observation,
    per env-step of the K-env batch over the benchmark block."""
    kw = env_kwargs(args)
    actions = record_actions(args.warmup + args.steps, seed=0)
    v = GRRSlamVectorEnv(num_envs=args.k, **kw)
    v.reset(seed=0)
    fb = v.filter_batch
    tally = {"env_steps": 0.0, "mapped": 0.0, "new": 0.0, "weighing_steps": 0.0}
    orig = fb.step_unchecked

    def counting(active: Any, controls: Any, obs: Any, counts: Any, dt: Any,
                 moments: bool = True) -> None:
        for j in np.flatnonzero(active):
            ids = obs[j, : counts[j], 0].astype(np.int64)
            m = int(fb.seen[j, ids].sum())
            tally["mapped"] += m
            tally["new"] += int(counts[j]) - m
            tally["weighing_steps"] += m > 0
            tally["env_steps"] += 1
        orig(active, controls, obs, counts, dt, moments)

    fb.step_unchecked = counting  # type: ignore[method-assign]
    for a in actions[args.warmup :]:
        v.step(np.repeat(a[None, :], args.k, axis=0))
    n = tally.pop("env_steps")
    return {key: val / n for key, val in tally.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=32)
    p.add_argument("--filter", default="fastslam2")
    p.add_argument("--resampler", default="grr")
    p.add_argument("--n-particles", type=int, default=50)
    p.add_argument("--observation", default="belief", help="belief | egocentric")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args()
    if args.filter != "fastslam2":
        raise SystemExit("the call counts below are FastSLAM 2.0's (--filter fastslam2)")
    c = count_calls(args)
    n = args.n_particles
    base = ns_per_call(_muladd, 1, args.rounds, 0.0)
    cost = {
        "atan2": ns_per_call(_atan2, 1, args.rounds, base),
        "sqrt": ns_per_call(_sqrt, 1, args.rounds, base),
        "log": ns_per_call(_log, 1, args.rounds, base),
        "sin+cos": ns_per_call(_sincos, 1, args.rounds, base, math.pi),
    }
    calls = {
        "atan2": n * 2 * c["mapped"],
        "sqrt": n * (2 * c["mapped"] + 3),
        "log": n * (c["mapped"] + 2 * c["weighing_steps"]),
        "sin+cos": n * (c["new"] + 2),
    }
    floor_us = sum(calls[f] * cost[f] for f in cost) / 1e3
    print(f"K = {args.k}, {n} particles, {args.steps} steps: per env-step {c['mapped']:.2f} "
          f"observations of mapped landmarks, {c['new']:.3f} of new ones, "
          f"{c['weighing_steps']:.3f} of the steps weigh")
    for f in cost:
        print(f"  {f:8s} {calls[f]:8.1f} calls/env-step x {cost[f]:6.2f} ns = "
              f"{calls[f] * cost[f] / 1e3:6.2f} us")
    print(f"  libm floor of the filter step: {floor_us:.1f} us per env-step")
    env = GRRSlamEnv(**env_kwargs(args))
    env.reset(seed=0)
    block = record_actions(args.warmup + args.steps, seed=0)
    time_single(env, block[: args.warmup])
    singles = [time_single(env, block[args.warmup :])[0] / args.steps * 1e6
               for _ in range(args.rounds)]  # fmt: skip
    single = float(np.median(singles))
    print(f"  single env: {single:.0f} us per step (median of {args.rounds}); a 10x batch has "
          f"{single / 10:.1f} us per env-step for everything, {single / 10 - floor_us:.1f} us "
          "of it above the libm floor")


if __name__ == "__main__":
    main()
