"""Replay cost on MRCLAM Dataset 7: a plain replay per robot, and the self-calibration's cost.

    .venv/bin/python benchmarks/bench_replay.py                 # robots 1-5
    .venv/bin/python benchmarks/bench_replay.py --robots 1 --repeats 1

For each robot (``--downsample 10``, the whole log cut at its sighting times, about 8,000 steps):
the wall time of one filter run as ``grr-slam replay`` builds it (FastSLAM 2.0, 50 particles,
RSR, each step's control covariance from the noise densities, range noise proportional to
range; :func:`grr_env.study.runner.replay` with its per-step bookkeeping) — median over
``--repeats`` seeds after a warm-up run — and the wall time of
:func:`grr_env.replay.noise.calibrate_self` with its defaults, as ``grr-slam replay`` runs it
(:func:`grr_env.replay.runner.resolve_noise`, no cache; 81 filter runs over the first 1,500
steps, 128 particles, after a short warm-up of the compiled kernels), as a multiple of the
plain replay. The dataset is found as the CLI finds it
(``--dataset``, ``$GRR_SLAM_DATA/MRCLAM_Dataset7``, ``../shared/data/mrclam/MRCLAM_Dataset7``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from grr_env.replay.mrclam import find_dataset
from grr_env.replay.noise import calibrate_self
from grr_env.replay.robust import registered_filter
from grr_env.replay.runner import ReplayConfig, base_trace, load_trace, resolve_noise
from grr_env.study.runner import replay


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, default=None)
    ap.add_argument("--robots", default="1,2,3,4,5")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    root = args.dataset or find_dataset()
    print(f"dataset {root}; median wall time [s] over {args.repeats} seeds (one core)")
    print("| robot | steps | replay [s] | self-calibration [s] | calibration / replay |")
    print("|---|---|---|---|---|")
    for robot in (int(r) for r in args.robots.split(",")):
        base = ReplayConfig(dataset=str(root), robot=robot, downsample=10, particles=50)
        calibrate_self(base_trace(base), max_steps=20, sweeps=1)  # read the log, warm the kernels
        t0 = time.perf_counter()
        cfg = resolve_noise(base)  # the self-calibration, as the replay makes it (no cache)
        cal = time.perf_counter() - t0
        trace = load_trace(cfg)
        with registered_filter("fastslam2", cfg, trace) as (name, _):
            replay(trace, cfg, name, "rsr", 99)  # warm the compiled kernels
            times = []
            for seed in range(args.repeats):
                t0 = time.perf_counter()
                replay(trace, cfg, name, "rsr", seed)
                times.append(time.perf_counter() - t0)
        med = float(np.median(times))
        print(f"| {robot} | {len(trace)} | {med:.2f} | {cal:.1f} | {cal / med:.1f} |", flush=True)


if __name__ == "__main__":
    main()
