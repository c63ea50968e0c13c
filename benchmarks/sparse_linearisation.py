"""How much the FastSLAM 2.0 proposal on Bailey's scenario depends on the linearisation point
and on the pose floor (issue 16's suspects), measured along a filter run.

One ``fastslam2`` run (``proposal="interval"``, ``refine="batch"``, 100 particles, stratified at
ESS < 0.75 N) per trace seed of the ``webmap`` world and preset. At every weighing step, before
the step, both refinements are computed from the same state (:func:`filters.kernels.
fs2_carry_proposal` with ``sequential`` false and true) and compared: the difference of the
proposal means as a Mahalanobis distance under the batch proposal covariance (max over
particles), and the largest relative entry difference of the covariances. The pose floor's share
of the accumulated prior is ``tr(Pv_t^-1 F_acc)`` (``F_acc``: the floor added over the
interval, max over particles) — the summed ratio floor variance / prior variance over the
prior's principal directions — with the smallest prior standard deviation (its weakest
direction).

    PYTHONPATH=$PWD python benchmarks/sparse_linearisation.py --seeds 4
"""

from __future__ import annotations

import argparse

import numpy as np

import filters
from filters import kernels
from filters.fastslam import FastSLAM2
from grr_env.simulate import preset_config, simulate


def measure(seed: int) -> dict[str, float]:
    """The figures of one run (module docstring)."""
    tr = simulate("webmap", "loop", seed=seed, config=preset_config("webmap"))
    f = filters.make("fastslam2", n_particles=100, seed=10_000 + seed, resampler="stratified",
                     resample_threshold=0.75, **tr.filter_params())
    assert isinstance(f, FastSLAM2)
    f.reset(tr.initial_pose)
    maha, relcov, share, min_sd, n_obs = [], [], [], [], []
    acc = 0
    for t in range(len(tr)):
        obs = tr.observations(t)
        u, dt = np.asarray(tr.controls[t], dtype=np.float64), float(tr.dt[t])
        acc += 1
        ids = obs[:, 0].astype(np.intp)
        known = f.seen[ids]
        if known.any():
            kid = np.ascontiguousarray(ids[known])
            kz = np.ascontiguousarray(obs[known, 1:])
            args = (f.poses, f.carried_covariances, u, dt, f.wheelbase, f._model_code,
                    f.control_cov, f._floor_cov, f.landmark_means, f.landmark_covs, kid, kz,
                    f.obs_cov)
            _, pv0, xb, pb = kernels.fs2_carry_proposal(*args, False)
            _, _, xs, ps = kernels.fs2_carry_proposal(*args, True)
            d = xs - xb
            d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
            maha.append(float(np.sqrt(np.einsum("ni,nij,nj->n", d, np.linalg.inv(pb), d)).max()))
            relcov.append(float(np.abs(ps - pb).max() / np.abs(pb).max()))
            share.append(float(np.einsum("nij,ji->n", np.linalg.inv(pv0), f._floor_cov * acc)
                               .max()))
            min_sd.append(float(np.sqrt(np.linalg.eigvalsh(pv0).min(axis=1)).min()))
            n_obs.append(kid.size)
            acc = 0
        elif obs.shape[0]:
            acc = 0
        f.step(u, obs, dt)
    return {
        "weighing_steps": len(maha),
        "mapped_obs_median": float(np.median(n_obs)),
        "mapped_obs_max": float(max(n_obs)),
        "steps_with_2plus": float(np.mean(np.array(n_obs) >= 2)),
        "maha_max": max(maha),
        "relcov_max": max(relcov),
        "floor_share_median": float(np.median(share)),
        "min_prior_sd": min(min_sd),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seeds", type=int, default=4, help="trace seeds 0 .. S-1")
    args = ap.parse_args(argv)
    print("| seed | weighing steps | mapped obs per step: median / max | share with >= 2 | "
          "max mean diff [sd] | max rel. cov diff | floor share (median) | min prior sd |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in range(args.seeds):
        r = measure(seed)
        print(f"| {seed} | {r['weighing_steps']} | {r['mapped_obs_median']:.0f} / "
              f"{r['mapped_obs_max']:.0f} | {r['steps_with_2plus']:.2f} | {r['maha_max']:.1e} | "
              f"{r['relcov_max']:.1e} | {r['floor_share_median']:.2f} | "
              f"{r['min_prior_sd']:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
