"""Leave-one-robot-out check of a pooled noise model on MRCLAM Dataset 7.

The replay learns nothing across robots: ``--noise self`` calibrates each robot on its own log.
The one thing a user could be tempted to learn once and reuse is a pooled noise model; this
checks how that generalises. For each robot ``r``: the median (per parameter) of the
self-calibrated models of the *other four* robots, replayed on ``r``.

    python docs/results/mrclam_loro.py --out results/mrclam [--runs 5]

``--out`` is the folder of the main validation run (``grr-slam replay --robot all ...``), whose
cached calibrations (``robotN/noise_*.json``) are reused; the replays go to ``OUT/loro/robotN``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from grr_env.replay.mrclam import find_dataset
from grr_env.replay.report import _q
from grr_env.replay.runner import ReplayConfig, replay_robot, resolve_noise
from grr_env.study.aggregate import Analysis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("results/mrclam"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--downsample", type=int, default=10)
    args = ap.parse_args()
    root = args.dataset or find_dataset()
    robots = (1, 2, 3, 4, 5)
    base = {
        r: ReplayConfig(
            dataset=str(root.resolve()), robot=r, downsample=args.downsample, runs=args.runs
        )  # fmt: skip
        for r in robots
    }
    own = {r: resolve_noise(c, args.out / f"robot{r}") for r, c in base.items()}
    print(
        "| robot | pooled model (others' median): σ_v, σ_ω, range σ/m, bearing σ | "
        "RSR pose RMS [m] | GRR pose RMS [m] | dead reckoning [m] | RSR / DR | GRR / DR |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in robots:
        others = [r2 for r2 in robots if r2 != r]
        assert all(own[o].noise_model is not None for o in others)
        params = np.median([np.asarray(own[o].noise_model) for o in others], axis=0)
        cfg = dataclasses.replace(
            base[r], noise_model=tuple(float(p) for p in params),
            noise_label=f"leave-one-robot-out: median of the self-calibrated models of robots "
            f"{', '.join(map(str, others))}",
        )  # fmt: skip
        rr = replay_robot(cfg, args.out / "loro" / f"robot{r}", plots=False,
                          analysis=Analysis(n_boot=1000))  # fmt: skip
        dr = rr.dr_values["rms_pose_error"]
        med = {res: _q(rr.per_run[("fastslam2", res)]["rms_pose_error"])
               for res in ("rsr", "grr")}  # fmt: skip
        sig = (np.sqrt(params[0]), np.sqrt(params[1]), params[2], params[3])
        print(f"| {r} | {sig[0]:.3g}, {sig[1]:.3g}, {sig[2]:.3g}, {sig[3]:.3g} | "
              f"{med['rsr'][0]:.3f} [{med['rsr'][1]:.3f}, {med['rsr'][2]:.3f}] | "
              f"{med['grr'][0]:.3f} [{med['grr'][1]:.3f}, {med['grr'][2]:.3f}] | {dr:.3f} | "
              f"{med['rsr'][0] / dr:.3f} | {med['grr'][0] / dr:.3f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
