"""Replay cost on MRCLAM Dataset 7: a plain replay per robot, and the self-calibration's cost.

    .venv/bin/python benchmarks/bench_replay.py                 # robots 1-5
    .venv/bin/python benchmarks/bench_replay.py --robots 1 --repeats 1

For each robot (``--downsample 10``, the whole log, about 6,000 steps): the wall time of one
filter run (FastSLAM 2.0, 50 particles, RSR, :func:`grr_env.study.runner.replay` with its
per-step bookkeeping) — median over ``--repeats`` seeds after a warm-up run — and the wall time of
:func:`grr_env.replay.noise.calibrate_self` with its defaults (81 filter runs over the first 1,500
steps, 32 particles), as a multiple of the plain replay. The dataset is found as the CLI finds it
(``--dataset``, ``$GRR_SLAM_DATA/MRCLAM_Dataset7``, ``../shared/data/mrclam/MRCLAM_Dataset7``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from grr_env.replay.mrclam import find_dataset
from grr_env.replay.noise import calibrate_self, default_model
from grr_env.replay.runner import ReplayConfig, base_trace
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
        cfg = ReplayConfig(dataset=str(root), robot=robot, downsample=10, particles=50,
                           noise="default", noise_model=(1.0, 1.0, 1.0, 1.0))  # fmt: skip
        trace = default_model().apply(base_trace(cfg))
        replay(trace, cfg, "fastslam2", "rsr", 99)  # warm the compiled kernels
        times = []
        for seed in range(args.repeats):
            t0 = time.perf_counter()
            replay(trace, cfg, "fastslam2", "rsr", seed)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        calibrate_self(trace)
        cal = time.perf_counter() - t0
        med = float(np.median(times))
        print(f"| {robot} | {len(trace)} | {med:.2f} | {cal:.1f} | {cal / med:.1f} |", flush=True)


if __name__ == "__main__":
    main()
