"""What FastSLAM reaches on MRCLAM Dataset 7 when its noise model is exactly right.

Each robot's real path (Vicon), its real sighting times and landmark identities, and its real
steps (the replay's defaults: ``--downsample 10``, sightings fused at their own time), but the
odometry and the sightings re-drawn from the filter's own white-noise model: the true controls
(from consecutive Vicon poses, the filter's mid-point unicycle model inverted, so integrating
them gives the path back) plus white noise of the robot's noise densities, and the true range
and bearing from that path plus the robot's range/bearing noise. The filter is then replayed
with exactly that model. Whatever error and inconsistency remain are the filter's own on this
geometry (blind stretches, 15 landmarks, 890 s), not a misspecified model.

Noise levels: ``--noise self`` (each robot's self-calibrated model, from the log alone, as the
replay uses it: range noise proportional to range) or ``--noise vicon`` (each robot's Vicon fit,
an oracle of the real noise's short-term size, constant range noise). Every run draws a new
synthetic log (seed: robot, run) and uses the replay's filter seed of that run.

Run from the project root:

    python docs/results/mrclam_semisynthetic.py --noise self --runs 10 --out results/mrclam

(``--out``: where the replay cached each robot's self-calibration, ``robotN/noise_*.json``;
a missing one is computed, ~25 s per robot). Prints one row per robot and the pooled medians.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from filters.motion import step as motion_step
from filters.motion import wrap_angle
from grr_env import metrics
from grr_env.replay.mrclam import find_dataset
from grr_env.replay.robust import registered_filter
from grr_env.replay.runner import ReplayConfig, dead_reckoning_record, load_trace, resolve_noise
from grr_env.study.config import run_seeds
from grr_env.study.runner import replay
from grr_env.trace import Trace


def true_controls(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """``(u (T, 2), poses (T + 1, 3))``: the controls that explain the ground truth under the
    mid-point unicycle model, and the path they integrate to from the true start."""
    assert trace.true_poses is not None
    gt = np.asarray(trace.true_poses, dtype=np.float64)
    dth = wrap_angle(np.diff(gt[:, 2]))
    mid = gt[:-1, 2] + 0.5 * dth
    d = np.diff(gt[:, :2], axis=0)
    dt = np.asarray(trace.dt, dtype=np.float64)
    u = np.column_stack([(d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid)) / dt, dth / dt])
    poses = np.empty_like(gt)
    poses[0] = gt[0]
    for t in range(len(trace)):
        poses[t + 1] = motion_step(trace.motion_model, poses[t][None], u[t], dt[t], 1.0)[0]
    return u, poses


def synthetic_log(trace: Trace, noise: tuple[float, float, float, float],
                  proportional: bool, seed: list[int]) -> Trace:  # fmt: skip
    """``trace`` with its odometry and sightings re-drawn from ``noise`` (module docstring)."""
    v_psd, w_psd, range_sigma, bearing_sigma = noise
    rng = np.random.default_rng(seed)
    u, poses = true_controls(trace)
    dt = np.asarray(trace.dt, dtype=np.float64)
    odo = u + rng.standard_normal(u.shape) * np.sqrt(np.array([v_psd, w_psd]) / dt[:, None])
    step_of = np.repeat(np.arange(len(trace)), np.diff(trace.obs_offsets))
    ids = trace.obs[:, 0].astype(np.intp)
    assert trace.landmarks is not None
    lm = np.asarray(trace.landmarks)[ids]
    at = poses[step_of + 1]
    r = np.hypot(lm[:, 0] - at[:, 0], lm[:, 1] - at[:, 1])
    b = wrap_angle(np.arctan2(lm[:, 1] - at[:, 1], lm[:, 0] - at[:, 0]) - at[:, 2])
    sr = range_sigma * (r if proportional else 1.0)
    obs = np.column_stack([
        ids, r + sr * rng.standard_normal(r.shape),
        wrap_angle(b + bearing_sigma * rng.standard_normal(b.shape)),
    ])  # fmt: skip
    return dataclasses.replace(trace, controls=odo, obs=obs, true_poses=poses)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--robots", default="1,2,3,4,5")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--noise", choices=("self", "vicon"), default="self")
    ap.add_argument("--resamplers", default="rsr,grr")
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--out", default="results/mrclam")
    args = ap.parse_args()
    dataset = Path(args.dataset) if args.dataset else find_dataset()
    resamplers = tuple(args.resamplers.split(","))
    pooled: dict[str, list[float]] = {r: [] for r in resamplers}
    pooled_nees: dict[str, list[float]] = {r: [] for r in resamplers}
    print(f"noise levels: {args.noise}; {args.runs} synthetic logs per robot; median [IQR]")
    print("| robot | resampler | pose RMS [m] | ÷ dead reckoning | median NEES |")
    print("|---|---|---|---|---|")
    for robot in (int(x) for x in args.robots.split(",")):
        cfg = ReplayConfig(dataset=str(dataset.resolve()), robot=robot, downsample=10,
                           runs=args.runs, resamplers=resamplers, particles=args.particles,
                           noise=args.noise)  # fmt: skip
        cache = Path(args.out) / f"robot{robot}" if args.noise == "self" else None
        cfg = resolve_noise(cfg, cache)
        assert cfg.noise_model is not None
        trace = load_trace(cfg)
        proportional = cfg.effective_range_noise == "proportional"
        for res in resamplers:
            rms, ratio, nees = [], [], []
            for run in range(args.runs):
                syn = synthetic_log(trace, cfg.noise_model, proportional, [robot, run])
                dr = metrics.run_rms(dead_reckoning_record(syn)["pose_error"])
                _, seed = run_seeds(cfg.seed, run)
                with registered_filter("fastslam2", cfg, syn) as (name, _):
                    rec = replay(syn, cfg, name, res, seed)
                e = metrics.run_rms(rec["pose_error"])
                rms.append(e)
                ratio.append(e / dr)
                nees.append(float(np.nanmedian(rec["nees"])))
            pooled[res] += rms
            pooled_nees[res] += nees
            print(f"| {robot} | {res} | {_q(rms)} | {_q(ratio)} | {_q(nees, 0)} |", flush=True)
    for res in resamplers:
        print(f"| all | {res} | {_q(pooled[res])} | | {_q(pooled_nees[res], 0)} |")


def _q(values: list[float], digits: int = 3) -> str:
    lo, med, hi = np.percentile(values, [25, 50, 75])
    return f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


if __name__ == "__main__":
    main()
