"""Step cost of per-particle ML data association against known association (medians, one core).

    .venv/bin/python benchmarks/bench_association.py            # all figures
    .venv/bin/python benchmarks/bench_association.py --quick    # fewer steps

1. FastSLAM 2.0 and 1.0, N = 50 and 500 particles, a 50-landmark map, 10 landmarks observed per
   step: ``association="known"`` (ids given) against ``"ml"`` (the same observations without ids).
2. ML step cost against map size (50 ... 1,000 landmarks, N = 100, 10 observed per step).
3. ML with clutter: every landmark within 3 m observed, Poisson(2) false detections per scan in
   that footprint, negative evidence on (``max_range`` 3 m).

The scenario is a steady state, as in ``bench_filter.py``: landmarks scattered 1-5 m around the
robot, all mapped in one untimed first step; each timed step moves the robot a little and
observes a random subset of the landmarks with noise (0.05 m, 1 deg), which the ML filter
associates itself (the landmarks are well separated against that noise). Known and ML runs of a
configuration are interleaved repetition by repetition so both see the same machine load; each
step is timed with ``perf_counter`` and the median and interquartile range over all timed steps
are printed, with the ML/known ratio of the medians.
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
MAX_RANGE = 6.0
VISIBLE_RANGE = 3.0  # footprint of the clutter scenario (section 3)


def _scenario(
    n_landmarks: int, n_obs: int, steps: int, clutter: float = 0.0, seed: int = 0,
    visible_range: float | None = None,
):
    """Controls and ``(k, 3)`` observations ``(id, range, bearing)`` (id -1: false detection).

    Each step observes ``n_obs`` random landmarks, or, with ``visible_range``, every landmark
    within that range (a footprint negative evidence can rely on), plus Poisson(``clutter``)
    false detections uniform in the footprint."""
    rng = np.random.default_rng(seed)
    # Landmarks at least 0.5 m apart (rejection sampling), 1-5 m from the start.
    pts: list[np.ndarray] = []
    while len(pts) < n_landmarks:
        ang, rad = rng.uniform(0, 2 * np.pi), np.sqrt(rng.uniform(1.0, 25.0))
        p = np.array([rad * np.cos(ang), rad * np.sin(ang)])
        if not pts or np.min(np.hypot(*(np.array(pts) - p).T)) > 0.5 * np.sqrt(50 / n_landmarks):
            pts.append(p)
    lms = np.array(pts)
    pose = np.zeros(3)
    u = np.array([0.5, 0.1])
    obs, ctrls = [], []
    for t in range(steps + 1):
        if t == 0:
            ids = np.arange(n_landmarks)
        elif visible_range is not None:
            ids = np.flatnonzero(np.hypot(*(lms - pose[:2]).T) <= visible_range)
        else:
            ids = rng.choice(n_landmarks, n_obs, replace=False)
        d = lms[ids] - pose[:2]
        r = np.hypot(d[:, 0], d[:, 1]) + rng.normal(0, 0.05, ids.size)
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2] + rng.normal(0, 0.017, ids.size))
        rows = np.column_stack([ids, r, b])
        if t and clutter:
            nc = rng.poisson(clutter)
            top = MAX_RANGE if visible_range is None else visible_range
            fake = np.column_stack(
                [np.full(nc, -1.0), rng.uniform(0.2, top, nc), rng.uniform(-np.pi, np.pi, nc)]
            )
            rows = np.vstack([rows, fake])
        obs.append(rows)
        ctrls.append(u + rng.normal(0, [0.1, 0.05]))
        pose = bicycle_step(pose, u, 0.1, 0.5)
    return ctrls, obs


def time_steps(
    name: str, association: str, n: int, f: int, k: int, steps: int, seed: int,
    clutter: float = 0.0,
) -> tuple[np.ndarray, float]:
    """Per-step wall times [s] of one run of ``steps`` timed steps, and the final mean map size
    (landmarks per particle)."""
    vis = VISIBLE_RANGE if clutter else None
    ctrls, obs = _scenario(f, k, steps, clutter, visible_range=vis)
    extra: dict[str, object] = {}
    if association == "ml":
        extra["association"] = "ml"
        if clutter:
            extra["association_params"] = {"prune": True, "max_range": VISIBLE_RANGE}
    flt = filters.make(name, resampler="rsr", n_particles=n, seed=seed, n_landmarks=f,
                       control_cov=Q, obs_cov=R, wheelbase=0.5, **extra)
    flt.reset(np.zeros(3))
    flt.step(ctrls[0], obs[0], 0.1)  # map everything, untimed
    times = []
    for t in range(1, steps + 1):
        t0 = time.perf_counter()
        flt.step(ctrls[t], obs[t], 0.1)
        times.append(time.perf_counter() - t0)
    size = float(flt.belief().diagnostics.get("map_size_mean", f))
    return np.asarray(times), size


def _fmt(ts: np.ndarray) -> str:
    q1, med, q3 = np.percentile(ts, [25, 50, 75]) * 1e3
    return f"median {med:8.4f} ms  (IQR {q1:.4f}-{q3:.4f} ms, {ts.size} steps)"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    steps, reps = (60, 2) if args.quick else (200, 4)
    print(f"cores visible: {os.cpu_count()}, numpy {np.__version__}")
    for name in ("fastslam2", "fastslam1"):
        print(f"\n1. {name}, F=50, 10 observed/step: known vs ml")
        for n in (50, 500):
            st = max(20, steps // (4 if n >= 500 else 1))
            known, ml, sizes = [], [], []
            for rep in range(reps):
                known.append(time_steps(name, "known", n, 50, 10, st, rep)[0])
                ts, size = time_steps(name, "ml", n, 50, 10, st, rep)
                ml.append(ts)
                sizes.append(size)
            a, b = np.concatenate(known), np.concatenate(ml)
            print(f"   N={n:4d} known: {_fmt(a)}")
            print(f"   N={n:4d} ml   : {_fmt(b)}  map {np.mean(sizes):.1f}/particle")
            print(f"   N={n:4d} ml/known median ratio: {np.median(b) / np.median(a):.2f}")

    print("\n2. fastslam2 ml, N=100, 10 observed/step: step cost vs map size")
    for f in (50, 200, 1000):
        runs = [time_steps("fastslam2", "ml", 100, f, 10, max(20, steps // 4), r)
                for r in range(reps)]
        ts = np.concatenate([r[0] for r in runs])
        print(f"   F={f:5d}: {_fmt(ts)}  map {np.mean([r[1] for r in runs]):.1f}/particle")

    print("\n3. fastslam2 ml, F=50, all within 3 m observed + Poisson(2) false/step, pruning on")
    for n in (50, 500):
        runs = [time_steps("fastslam2", "ml", n, 50, 10, max(20, steps // 4), r, 2.0)
                for r in range(reps)]
        ts = np.concatenate([r[0] for r in runs])
        print(f"   N={n:4d}: {_fmt(ts)}  map {np.mean([r[1] for r in runs]):.1f}/particle")


if __name__ == "__main__":
    main()
