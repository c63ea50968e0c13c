"""How much of the Dataset 7 pose error is a rigid motion of the whole estimate (issue 11).

A SLAM estimate is anchored by its start pose only. An early heading error rotates the whole
map and path about the start, and the replay's pose RMS (the raw error against Vicon) counts
that rotation at every step. The SLAM field's absolute trajectory error (ATE) first applies the
best rigid motion (:func:`grr_env.metrics.aligned_position_rms`; what ``evo_ape tum GT EST
--align`` computes on the replay's TUM files). This reports both, per robot, for the runs of
the main validation table (the defaults, ``--noise self``) and for dead reckoning.

    grr-slam replay --robot all --resamplers rsr,grr --runs 10 --downsample 10 --out results/mrclam
    python docs/results/mrclam_aligned.py --out results/mrclam [--runs 10]

``--out`` is that run's folder: its records are reused (a missing one is computed, as
``grr-slam replay`` would). The aligned error is a diagnostic beside the raw error, not a
replacement for it: issue 11's goals are stated on the raw error.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from grr_env import metrics
from grr_env.replay.mrclam import find_dataset
from grr_env.replay.report import _q
from grr_env.replay.runner import (
    ReplayConfig,
    dead_reckoning_record,
    load_trace,
    replay_robot,
    resolve_noise,
)
from grr_env.trace import Trace

#: Time constants [s] of the command-lag check.
LAGS: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.5)


def _cell(values: list[float], digits: int = 3) -> str:
    med, lo, hi, _ = _q(np.asarray(values, dtype=np.float64))
    return f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def commanded_vs_true_turn(trace: Trace, seconds: float) -> tuple[float, float]:
    """Heading change [deg] over the first ``seconds``: integrated commands, and Vicon's."""
    n = int(np.searchsorted(np.cumsum(trace.dt), seconds)) + 1
    cmd = float(np.sum(trace.controls[:n, 1] * trace.dt[:n]))
    assert trace.true_poses is not None
    th = np.unwrap(trace.true_poses[: n + 1, 2])
    return math.degrees(cmd), math.degrees(float(th[-1] - th[0]))


def lagged_heading_error(trace: Trace, tau: float, seconds: float = 10.0) -> float:
    """Dead reckoning's heading error [deg] after ``seconds`` with the commands passed through
    a first-order lag of time constant ``tau`` [s] (the mean velocity over each step of the
    lag's exact response to the step-wise commands; ``tau = 0``: the commands)."""
    assert trace.true_poses is not None
    s, heading = np.zeros(2), float(trace.initial_pose[2])
    n = int(np.searchsorted(np.cumsum(trace.dt), seconds)) + 1
    for u, h in zip(trace.controls[:n], trace.dt[:n], strict=True):
        if tau > 0:
            e = math.exp(-h / tau)
            mean = u + (s - u) * tau * (1.0 - e) / h
            s = u + (s - u) * e
        else:
            mean = u
        heading += float(mean[1]) * h
    return math.degrees(float(np.angle(np.exp(1j * (heading - trace.true_poses[n, 2])))))


def heading_vs_travel(trace: Trace, window: int = 10) -> float:
    """Median [deg] of (direction of travel - Vicon heading) over ``window``-step stretches
    that drive straight (Vicon turns < 3 deg, commands > 0.05 m/s, > 2.5 cm/s travelled): a
    constant offset would mean the ground-truth heading is not the robot's."""
    assert trace.true_poses is not None
    p = trace.true_poses
    th = np.unwrap(p[:, 2])
    d = p[window:, :2] - p[:-window, :2]
    v = np.lib.stride_tricks.sliding_window_view(trace.controls[:, 0], window).min(axis=1)
    v = v[: len(d)]
    off = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - 0.5 * (th[window:] + th[:-window]))))
    ok = (
        (np.hypot(d[:, 0], d[:, 1]) > 0.005 * window)
        & (np.abs(th[window:] - th[:-window]) < math.radians(3.0))
        & (v > 0.05)
    )
    return math.degrees(float(np.median(off[ok])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("results/mrclam"))
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--downsample", type=int, default=10)
    ap.add_argument("--md", type=Path, default=None, help="also write the tables here")
    args = ap.parse_args()
    root = args.dataset or find_dataset()
    resamplers = ("rsr", "grr")
    lines = [
        "| robot | run | raw pose RMS [m] | aligned (ATE) [m] | ATE ÷ dead reckoning's ATE "
        "| rotation removed [deg] |",
        "|---|---|---|---|---|---|",
    ]
    pooled: dict[str, list[tuple[float, float]]] = {r: [] for r in resamplers}
    why = [
        "| robot | first 1.2 s: commanded / Vicon turn [deg] | dead reckoning's heading error "
        "at 10 s with a command lag of 0 / 0.1 / 0.2 / 0.3 / 0.5 s [deg] | direction of travel "
        "− Vicon heading, median [deg] |",
        "|---|---|---|---|",
    ]
    for robot in (1, 2, 3, 4, 5):
        cfg = ReplayConfig(
            dataset=str(root.resolve()),
            robot=robot,
            downsample=args.downsample,
            runs=args.runs,
            resamplers=resamplers,
        )
        out = args.out / f"robot{robot}"
        rr = replay_robot(cfg, out, workers=1, progress=False, plots=False)
        trace = load_trace(resolve_noise(cfg, out))
        if trace.true_poses is None:
            raise SystemExit(f"robot {robot}: the log has no ground truth")
        truth = np.asarray(trace.true_poses[1:], dtype=np.float64)
        cmd, vic = commanded_vs_true_turn(trace, 1.2)
        lags = " / ".join(f"{lagged_heading_error(trace, t):+.1f}" for t in LAGS)
        why.append(
            f"| {robot} | {cmd:+.1f} / {vic:+.1f} | {lags} | {heading_vs_travel(trace):+.2f} |"
        )
        dr = np.asarray(dead_reckoning_record(trace)["pose_mean"], dtype=np.float64)
        raw = metrics.run_rms(metrics.position_errors(dr, truth[: len(dr)]))
        ate, rot, _ = metrics.aligned_position_rms(dr, truth[: len(dr)])
        lines.append(
            f"| {robot} | dead reckoning | {raw:.3f} | {ate:.3f} | 1 | {math.degrees(rot):+.1f} |"
        )
        for res in resamplers:
            raws, ates, rots = [], [], []
            for rec in rr.result.records[("fastslam2", res)]:
                est = np.asarray(rec["pose_mean"], dtype=np.float64)
                tru = truth[: len(est)]
                raws.append(metrics.run_rms(metrics.position_errors(est, tru)))
                a, r, _ = metrics.aligned_position_rms(est, tru)
                ates.append(a)
                rots.append(math.degrees(r))
            pooled[res] += list(zip(raws, ates, strict=True))
            lines.append(
                f"| {robot} | fastslam2 + {res.upper()} ({len(raws)} seeds) | {_cell(raws)} | "
                f"{_cell(ates)} | {_cell([x / ate for x in ates])} | {_cell(rots, 1)} |"
            )
    lines += [
        "",
        "| pooled (5 robots × seeds) | raw pose RMS [m] | aligned (ATE) [m] |",
        "|---|---|---|",
    ]
    for res in resamplers:
        v = np.asarray(pooled[res])
        lines.append(
            f"| fastslam2 + {res.upper()} | {_cell(list(v[:, 0]))} | {_cell(list(v[:, 1]))} |"
        )
    lines += ["", *why]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.md is not None:
        args.md.write_text(text)


if __name__ == "__main__":
    main()
