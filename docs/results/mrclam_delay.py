"""Is there a delay between MRCLAM's odometry commands and the motion? (Dataset 7, Vicon oracle.)

Run from the project root: ``python docs/results/mrclam_delay.py [DATASET_DIR] [--write DIR]``.
Prints, per robot and candidate delay ``d`` [s] (the odometry's time stamps shifted by ``+d``),
the robust sigmas of :func:`grr_env.replay.noise.fit_vicon`: the 1-s windowed forward-speed and
turn-rate residuals against the ground truth. With ``--write DIR`` it also writes each robot's
log with the odometry delayed by 0 and 0.2 s as CSV logs (``DIR/r<robot>_lag<d>``,
:mod:`grr_env.replay.csv`), for ``grr-slam replay --format csv DIR/r1_lag0.2 ...``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from grr_env.replay.csv import write_csv_log
from grr_env.replay.log import Log, clean_log
from grr_env.replay.mrclam import find_dataset, read_log
from grr_env.replay.noise import fit_vicon

DELAYS: tuple[float, ...] = (-0.3, -0.1, 0.0, 0.1, 0.2, 0.3, 0.5, 0.8)


def delayed(log: Log, delay: float) -> Log:
    """``log`` with its odometry time stamps shifted by ``+delay`` seconds."""
    rows = log.odometry.rows.copy()
    rows[:, 0] += delay
    return replace(log, odometry=replace(log.odometry, rows=rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", type=Path, default=None)
    ap.add_argument("--write", type=Path, default=None, metavar="DIR")
    args = ap.parse_args()
    root = args.dataset or find_dataset()
    print("robot | " + " | ".join(f"{d:+.1f} s: v / omega sigma" for d in DELAYS))
    for robot in range(1, 6):
        raw = read_log(root, robot)
        log = clean_log(raw)
        cells = []
        for d in DELAYS:
            f = fit_vicon(delayed(log, d))
            cells.append(f"{f['v_sigma']:.4f} / {f['omega_sigma']:.4f}")
        print(f"{robot} | " + " | ".join(cells))
        if args.write is not None:
            for d in (0.0, 0.2):
                write_csv_log(args.write / f"r{robot}_lag{d}", delayed(raw, d))


if __name__ == "__main__":
    main()
