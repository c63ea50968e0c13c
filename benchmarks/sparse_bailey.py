"""Independent check: a plain numpy FastSLAM 2.0 written from Bailey and Nieto's simulator
(``fastslam2_sim.m``: ``predict`` with the accumulated ``Pv``, ``sample_proposal`` one
observation at a time, ``feature_update``, ``resample_particles`` with stratified resampling when
``Neff < 0.75 N``, ``add_feature``; no pose floor), run on the same ``webmap`` traces as the
project's ``fastslam2`` (``proposal="interval"``), paired over trace seeds.

It answers whether the project's filter behaves as the reference algorithm does on the same data
(issue 16): if the two differ in position RMSE only as two runs of one filter differ, the gap
to the reference's published medians is not the filter's. Slow (a Python loop over particles at
the observation steps): ~10-20 s per run.

    PYTHONPATH=$PWD python benchmarks/sparse_bailey.py --seeds 20 \\
        --out docs/results/sparse/webmap_bailey
"""

from __future__ import annotations

import argparse
import csv
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.sparse_proposals import replay
from grr_env.simulate import preset_config, simulate
from grr_env.study.stats import wilcoxon_p
from grr_env.trace import Trace


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _jac(xv: np.ndarray, lm: np.ndarray, pf: np.ndarray, r: np.ndarray):
    """Predicted observation, Hv, Hf and Sf of one landmark (``compute_jacobians``)."""
    dx, dy = lm[0] - xv[0], lm[1] - xv[1]
    d2 = dx * dx + dy * dy
    d = np.sqrt(d2)
    zp = np.array([d, _wrap(np.arctan2(dy, dx) - xv[2])])
    hv = np.array([[-dx / d, -dy / d, 0.0], [dy / d2, -dx / d2, -1.0]])
    hf = np.array([[dx / d, dy / d], [-dy / d2, dx / d2]])
    return zp, hv, hf, hf @ pf @ hf.T + r


def _log_gauss(v: np.ndarray, s: np.ndarray) -> float:
    _, logdet = np.linalg.slogdet(s)
    return float(-0.5 * v @ np.linalg.solve(s, v) - 0.5 * logdet - 0.5 * v.size * np.log(2 * np.pi))


def _sample(rng: np.random.Generator, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    try:
        chol = np.linalg.cholesky(p)
    except np.linalg.LinAlgError:  # rounding: Bailey's chol would fail here too
        chol = np.linalg.cholesky(0.5 * (p + p.T) + 1e-15 * np.trace(p) * np.eye(3))
    return x + chol @ rng.standard_normal(3)


def run_bailey(trace: Trace, n: int, seed: int, steps: int | None = None) -> float:
    """Position RMSE [m] (weighted mean of the particles' poses at every control step) over the
    first ``steps`` control steps (default: all).

    It draws from ``np.random.default_rng(seed)`` in the order ``fastslam2`` does (``N x 3``
    standard normals at each step that samples, ``N`` uniforms at each stratified resampling),
    so ``fastslam2`` with ``pose_floor=0`` and ``refine="sequential"`` (Bailey's choices) and the
    same seed runs the same filter to rounding (``tests/test_fastslam_bailey.py``)."""
    rng = np.random.default_rng(seed)
    prm = trace.filter_params()
    q, r, wb = np.asarray(prm["control_cov"]), np.asarray(prm["obs_cov"]), prm["wheelbase"]
    f = trace.n_landmarks
    xv = np.tile(np.asarray(trace.initial_pose, dtype=np.float64), (n, 1))
    pv = np.zeros((n, 3, 3))
    logw = np.full(n, -np.log(n))
    xf = np.zeros((n, f, 2))
    pf = np.zeros((n, f, 2, 2))
    seen = np.zeros(f, dtype=bool)
    assert trace.true_poses is not None
    truth = trace.true_poses[1:]
    t_n = len(trace) if steps is None else min(int(steps), len(trace))
    err2 = np.empty(t_n)
    for t in range(t_n):
        (v, g), dt = trace.controls[t], float(trace.dt[t])
        # predict: Pv <- Gv Pv Gv^T + Gu Q Gu^T (Jacobians at the pose before), mean noise-free
        a = g + xv[:, 2]
        gv = np.tile(np.eye(3), (n, 1, 1))
        gv[:, 0, 2] = -v * dt * np.sin(a)
        gv[:, 1, 2] = v * dt * np.cos(a)
        gu = np.zeros((n, 3, 2))
        gu[:, 0, 0], gu[:, 0, 1] = dt * np.cos(a), -v * dt * np.sin(a)
        gu[:, 1, 0], gu[:, 1, 1] = dt * np.sin(a), v * dt * np.cos(a)
        gu[:, 2, 0], gu[:, 2, 1] = dt * np.sin(g) / wb, v * dt * np.cos(g) / wb
        pv = gv @ pv @ np.swapaxes(gv, 1, 2) + gu @ q @ np.swapaxes(gu, 1, 2)
        xv = np.column_stack([xv[:, 0] + v * dt * np.cos(a), xv[:, 1] + v * dt * np.sin(a),
                              _wrap(xv[:, 2] + v * dt * np.sin(g) / wb)])
        obs = trace.observations(t)
        if obs.shape[0]:
            ids = obs[:, 0].astype(int)
            known = seen[ids]
            idf, zf = ids[known], obs[known, 1:]
            idn, zn = ids[~known], obs[~known, 1:]
            if idf.size:
                for p in range(n):
                    x0, p0 = xv[p].copy(), pv[p].copy()
                    x, pp = x0.copy(), p0.copy()
                    for j, z in zip(idf, zf, strict=True):  # sample_proposal
                        zp, hv, _, sf = _jac(x, xf[p, j], pf[p, j], r)
                        sfi = np.linalg.inv(sf)
                        innov = z - zp
                        innov[1] = _wrap(innov[1])
                        pp = np.linalg.inv(hv.T @ sfi @ hv + np.linalg.inv(pp))
                        x = x + pp @ hv.T @ sfi @ innov
                    xs = _sample(rng, x, pp)
                    like = 0.0
                    for j, z in zip(idf, zf, strict=True):
                        zp, _, _, sf = _jac(xs, xf[p, j], pf[p, j], r)
                        innov = z - zp
                        innov[1] = _wrap(innov[1])
                        like += _log_gauss(innov, sf)
                    d0, d1 = x0 - xs, x - xs
                    d0[2], d1[2] = _wrap(d0[2]), _wrap(d1[2])
                    logw[p] += like + _log_gauss(d0, p0) - _log_gauss(d1, pp)
                    xv[p], pv[p] = xs, 0.0
                    for j, z in zip(idf, zf, strict=True):  # feature_update
                        zp, _, hf, sf = _jac(xs, xf[p, j], pf[p, j], r)
                        innov = z - zp
                        innov[1] = _wrap(innov[1])
                        k = pf[p, j] @ hf.T @ np.linalg.inv(sf)
                        xf[p, j] = xf[p, j] + k @ innov
                        pf[p, j] = pf[p, j] - k @ sf @ k.T
                logw -= logw.max()
                w = np.exp(logw)
                w /= w.sum()
                logw = np.log(w)
                if 1.0 / np.sum(w**2) < 0.75 * n:  # stratified resample
                    sel = (np.arange(n) + rng.random(n)) / n
                    keep = np.minimum(np.searchsorted(np.cumsum(w), sel), n - 1)
                    xv, pv, xf, pf = xv[keep], pv[keep], xf[keep], pf[keep]
                    logw = np.full(n, -np.log(n))
            if idn.size:
                if not idf.size:
                    for p in range(n):
                        xv[p] = _sample(rng, xv[p], pv[p])
                    xv[:, 2] = _wrap(xv[:, 2])
                    pv[:] = 0.0
                for j, (rr, b) in zip(idn, zn, strict=True):  # add_feature
                    s, c = np.sin(xv[:, 2] + b), np.cos(xv[:, 2] + b)
                    xf[:, j] = np.column_stack([xv[:, 0] + rr * c, xv[:, 1] + rr * s])
                    gz = np.stack([np.column_stack([c, -rr * s]), np.column_stack([s, rr * c])],
                                  axis=1)
                    pf[:, j] = gz @ r @ np.swapaxes(gz, 1, 2)
                    seen[j] = True
        w = np.exp(logw - logw.max())
        w /= w.sum()
        mx, my = w @ xv[:, 0], w @ xv[:, 1]
        err2[t] = (mx - truth[t, 0]) ** 2 + (my - truth[t, 1]) ** 2
    return float(np.sqrt(err2.mean()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-start", type=int, default=0, help="first trace seed")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    cfg = preset_config("webmap")
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.seed_start, args.seed_start + args.seeds):
        trace = simulate("webmap", "loop", seed=seed, config=cfg)
        b = run_bailey(trace, 100, 30_000 + seed)
        ours = replay(trace, "interval", 100, "stratified", 0.75, seed=10_000 + seed)["rmse_pos"]
        rows.append({"seed": seed, "bailey_numpy": b, "fastslam2_interval": ours})
        print(f"seed {seed}: bailey {b:.3f} m, ours {ours:.3f} m "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.with_suffix(".csv").open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    a = np.array([r["bailey_numpy"] for r in rows])
    o = np.array([r["fastslam2_interval"] for r in rows])

    def q(x: np.ndarray) -> str:
        return (f"{np.median(x):.2f} [{np.percentile(x, 25):.2f}, {np.percentile(x, 75):.2f}] "
                f"({x.max():.1f})")

    lines = [
        "# Bailey's FastSLAM 2.0 (numpy, from his simulator) vs fastslam2 on `webmap`",
        "",
        f"{args.seeds} trace seeds ({args.seed_start}-{args.seed_start + args.seeds - 1}), "
        "one run each, 100 particles, stratified at ESS < 0.75 N.",
        "",
        "| filter | position RMSE [m]: median [Q1, Q3] (max) |",
        "|---|---|",
        f"| Bailey's algorithm (numpy) | {q(a)} |",
        f"| fastslam2 (interval, batch) | {q(o)} |",
        f"| paired diff ours - Bailey | {np.median(o - a):+.2f} [{np.percentile(o - a, 25):+.2f}, "
        f"{np.percentile(o - a, 75):+.2f}]; ours lower on {int(np.sum(o < a))}/{a.size}; "
        f"signed-rank p = {wilcoxon_p(o, a):.2g} |",
        "",
        f"Command (wall time {time.perf_counter() - t0:.0f} s, shared 2-core machine):",
        "",
        "    PYTHONPATH=$PWD python benchmarks/sparse_bailey.py " + " ".join(
            shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:])),
        "",
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
