"""Speed of one FastSLAM step (median over repeated steps, one core).

    .venv/bin/python benchmarks/bench_filter.py            # all three figures
    .venv/bin/python benchmarks/bench_filter.py --quick    # fewer repeats

1. FastSLAM 2.0 step, 100 particles, 8 landmarks, 6 observed per step (target <= 0.3 ms).
2. FastSLAM 2.0, 50 particles, 50-landmark map, 10 observed per step: GRR's step time vs RSR's.
3. Step cost against particle count (10 ... 1,000) and map size (50 ... 5,000 landmarks, 10
   observed per step).
4. Sparse observations (issue 16; target <= 0.06 ms): FastSLAM 2.0, 100 particles, stratified
   resampling at ESS < 0.75 N, on Bailey's scenario (world ``webmap``, preset ``webmap``:
   controls at 40 Hz, an observation every 9th control), both proposals and the carried prior
   with ``refine="sequential"``: the median over all steps, and over the observation steps and
   the silent steps separately.

    .venv/bin/python benchmarks/bench_filter.py --sparse    # only figure 4

The scenario is a steady state: every landmark is mapped before timing starts; each timed step
moves the robot a little on a circle and observes a fixed-size subset of landmarks with noise. The
filter is stepped in a loop; each step is timed with ``perf_counter``; the median and the
interquartile range over all timed steps of several repetitions are printed.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import filters
from filters.motion import bicycle_step, wrap_angle

R = np.diag([0.05**2, np.deg2rad(1.0) ** 2])
Q = np.diag([0.1**2, np.deg2rad(3.0) ** 2])


def _scenario(n_landmarks: int, n_obs: int, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    ang = rng.uniform(0, 2 * np.pi, n_landmarks)
    rad = rng.uniform(1.0, 5.0, n_landmarks)
    lms = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    pose = np.zeros(3)
    u = np.array([0.5, 0.1])
    obs = []
    ctrls = []
    for t in range(steps + 1):
        ids = np.arange(n_landmarks) if t == 0 else rng.choice(n_landmarks, n_obs, replace=False)
        d = lms[ids] - pose[:2]
        r = np.hypot(d[:, 0], d[:, 1]) + rng.normal(0, 0.05, ids.size)
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2] + rng.normal(0, 0.017, ids.size))
        obs.append(np.column_stack([ids, r, b]))
        ctrls.append(u + rng.normal(0, [0.1, 0.05]))
        pose = bicycle_step(pose, u, 0.1, 0.5)
    return ctrls, obs


def time_steps(
    name: str, resampler: str, n: int, f: int, k: int, steps: int, repeats: int
) -> np.ndarray:
    """Per-step wall times [s] of ``repeats`` runs of ``steps`` timed steps each."""
    ctrls, obs = _scenario(f, k, steps)
    times = []
    for rep in range(repeats):
        flt = filters.make(name, resampler=resampler, n_particles=n, seed=rep, n_landmarks=f,
                           control_cov=Q, obs_cov=R, wheelbase=0.5)
        flt.reset(np.zeros(3))
        flt.step(ctrls[0], obs[0], 0.1)  # map everything, untimed
        for t in range(1, steps + 1):
            t0 = time.perf_counter()
            flt.step(ctrls[t], obs[t], 0.1)
            times.append(time.perf_counter() - t0)
    return np.asarray(times)


def time_sparse(
    proposal: str, steps: int, repeats: int, refine: str = "batch"
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step wall times [s] on the first ``steps`` steps of a ``webmap`` trace, and a mask
    of the steps with observations (figure 4)."""
    from grr_env.simulate import preset_config, simulate

    trace = simulate("webmap", "loop", seed=0, config=preset_config("webmap"))
    steps = min(steps, len(trace))
    has_obs = np.diff(trace.obs_offsets)[:steps] > 0
    params = trace.filter_params()
    times = []
    for rep in range(repeats + 1):  # the first repetition warms up and is not kept
        flt = filters.make("fastslam2", proposal=proposal, resampler="stratified",
                           n_particles=100, seed=rep, resample_threshold=0.75, refine=refine,
                           **params)
        flt.reset(trace.initial_pose)
        ts = np.empty(steps)
        for t in range(steps):
            u, z, dt = trace.controls[t], trace.observations(t), float(trace.dt[t])
            t0 = time.perf_counter()
            flt.step(u, z, dt)
            ts[t] = time.perf_counter() - t0
        if rep:
            times.append(ts)
    return np.concatenate(times), np.tile(has_obs, repeats)


def _fmt(ts: np.ndarray) -> str:
    q1, med, q3 = np.percentile(ts, [25, 50, 75]) * 1e3
    return f"median {med:.4f} ms  (IQR {q1:.4f}-{q3:.4f} ms, {ts.size} steps)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sparse", action="store_true", help="only figure 4")
    args = ap.parse_args()
    steps, reps = (100, 3) if args.quick else (300, 5)
    print(f"cores visible: {os.cpu_count()}, numpy {np.__version__}")
    if args.sparse:
        _sparse(args.quick)
        return
    print("\n1. FastSLAM 2.0, N=100, F=8, 6 observed/step (target <= 0.3 ms)")
    for res in ("rsr", "grr"):
        print(f"   {res:4s}: {_fmt(time_steps('fastslam2', res, 100, 8, 6, steps, reps))}")
    print("   fastslam1 rsr:", _fmt(time_steps("fastslam1", "rsr", 100, 8, 6, steps, reps)))

    print("\n2. FastSLAM 2.0, N=50, F=50, 10 observed/step: GRR vs RSR")
    # Interleave repetitions so both see the same machine load.
    t_rsr, t_grr = [], []
    for _ in range(reps):
        t_rsr.append(time_steps("fastslam2", "rsr", 50, 50, 10, steps, 1))
        t_grr.append(time_steps("fastslam2", "grr", 50, 50, 10, steps, 1))
    a, b = np.concatenate(t_rsr), np.concatenate(t_grr)
    print(f"   rsr: {_fmt(a)}")
    print(f"   grr: {_fmt(b)}")
    print(f"   GRR/RSR median ratio: {np.median(b) / np.median(a):.3f} "
          f"({100 * (np.median(b) / np.median(a) - 1):+.1f}%)")

    print("\n3a. step cost vs particle count (F=50, 10 observed)")
    for n in (10, 30, 100, 300, 1000):
        ts = time_steps("fastslam2", "grr", n, 50, 10, max(30, steps // 3), 2)
        print(f"   N={n:5d}: {_fmt(ts)}")
    print("\n3b. step cost vs map size (N=100, 10 observed)")
    for f in (50, 500, 1000, 5000):
        ts = time_steps("fastslam2", "grr", 100, f, 10, max(20, steps // 6), 2)
        print(f"   F={f:5d}: {_fmt(ts)}")

    _sparse(args.quick)


def _sparse(quick: bool) -> None:
    print("\n4. sparse observations: FastSLAM 2.0, N=100, webmap, stratified at ESS < 0.75 N "
          "(target <= 0.06 ms)")
    n_steps, reps = (1500, 2) if quick else (4000, 3)
    for proposal, refine in (("interval", "batch"), ("interval", "sequential"),
                             ("per_step", "batch")):
        ts, obs = time_sparse(proposal, n_steps, reps, refine)
        name = f"{proposal}/{refine}"
        print(f"   {name:19s} all steps:   {_fmt(ts)}")
        print(f"   {'':19s} observation: {_fmt(ts[obs])}")
        print(f"   {'':19s} silent:      {_fmt(ts[~obs])}")


if __name__ == "__main__":
    main()
