"""FastSLAM 2.0 over sparse observations: the carried prior (``interval``) against ``per_step``.

Paired over seeds: for each seed one trace is simulated and both proposals replay it with the
same filter seed (common random numbers). Per run: position RMSE over every step [m] (the
belief's mean pose against the truth), heading RMSE [deg], resampling count, mean ESS over the
steps that weigh (observations of mapped landmarks; ESS before resampling), the median pose NEES
over those steps (NaN where the belief's covariance is singular, e.g. every particle a copy of
one, is skipped), and the median step time. Reported: median and quartiles of each, the paired
difference (interval - per_step) with its median and quartiles, how many seeds improved, and
the Wilcoxon signed-rank p of the paired differences.

    PYTHONPATH=$PWD python benchmarks/sparse_proposals.py --preset sparse --world paper \\
        --route lap --seeds 30 --particles 50 --out docs/results/sparse/paper_sparse
    PYTHONPATH=$PWD python benchmarks/sparse_proposals.py --preset webmap --world webmap \\
        --route loop --seeds 30 --particles 100 --resampler stratified --threshold 0.75 \\
        --out docs/results/sparse/webmap

``--a`` / ``--b`` choose the two filters compared (default ``interval`` against ``per_step``):
a proposal, optionally with ``/REFINE`` (``batch`` or ``sequential``, ``FastSLAM2(refine=)``)
and ``/floor=F`` (``pose_floor``), e.g. ``--a interval/sequential --b interval``.

Writes ``OUT.csv`` (one row per seed and proposal) and ``OUT.md`` (the summary and command).
"""

from __future__ import annotations

import argparse
import csv
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import filters
from filters.motion import wrap_angle
from grr_env import metrics
from grr_env.simulate import SIM_PRESETS, SimConfig, preset_config, simulate
from grr_env.study.stats import wilcoxon_p
from grr_env.trace import Trace

PROPOSALS = ("interval", "per_step")
METRICS = (
    ("rmse_pos", "position RMSE [m]", "lower"),
    ("rmse_heading_deg", "heading RMSE [deg]", "lower"),
    ("resamples", "resampling count", "lower"),
    ("mean_ess", "mean ESS at weighing steps", "higher"),
    ("median_nees", "median pose NEES at weighing steps (3 DOF)", "closer to 3"),
    ("step_ms", "median step time [ms]", "lower"),
)


def variant_params(spec: str) -> dict[str, Any]:
    """``FastSLAM2`` parameters of a variant ``PROPOSAL[/REFINE][/floor=F]`` (module docs)."""
    parts = spec.split("/")
    out: dict[str, Any] = {"proposal": parts[0]}
    for part in parts[1:]:
        if part.startswith("floor="):
            out["pose_floor"] = float(part[len("floor="):])
        else:
            out["refine"] = part
    return out


def replay(trace: Trace, proposal: str, particles: int, resampler: str,
           threshold: float | None, seed: int, steps: int | None = None) -> dict[str, float]:
    """One run's per-run figures (module docstring) over the first ``steps`` control steps
    (default: all); ``proposal`` is a variant spec."""
    flt = filters.make("fastslam2", resampler=resampler,
                       n_particles=particles, seed=seed, resample_threshold=threshold,
                       **{**trace.filter_params(), **variant_params(proposal)})
    flt.reset(trace.initial_pose)
    assert trace.true_poses is not None
    truth = trace.true_poses[1:]
    t_n = len(trace) if steps is None else min(int(steps), len(trace))
    est = np.empty((t_n, 3))
    ess, nees, times = [], [], np.empty(t_n)
    resamples = 0
    seen = np.zeros(trace.n_landmarks, dtype=bool)
    for t in range(t_n):
        obs = trace.observations(t)
        ids = obs[:, 0].astype(int)
        weighs = bool(seen[ids].any())
        t0 = time.perf_counter()
        flt.step(trace.controls[t], obs, float(trace.dt[t]))
        times[t] = time.perf_counter() - t0
        seen[ids] = True
        b = flt.belief()
        est[t] = b.pose_mean
        resamples += int(b.resampled)
        if weighs:
            ess.append(b.ess)
            nees.append(float(metrics.pose_nees(b.pose_mean, b.pose_cov, truth[t])))
    truth = truth[:t_n]
    err = np.hypot(est[:, 0] - truth[:, 0], est[:, 1] - truth[:, 1])
    head = wrap_angle(est[:, 2] - truth[:, 2])
    return {
        "rmse_pos": float(np.sqrt(np.mean(err**2))),
        "rmse_heading_deg": float(np.degrees(np.sqrt(np.mean(head**2)))),
        "resamples": float(resamples),
        "mean_ess": float(np.mean(ess)) if ess else float("nan"),
        "median_nees": float(np.nanmedian(nees)) if nees else float("nan"),
        "step_ms": float(np.median(times) * 1e3),
        "weighing_steps": float(len(ess)),
        "steps": float(t_n),
    }


def _q(v: np.ndarray) -> str:
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{med:.4g} [{q1:.4g}, {q3:.4g}]"


def summary(rows: list[dict[str, Any]], names: tuple[str, str] = PROPOSALS) -> list[str]:
    """Markdown table of medians, quartiles (and the maximum) and paired differences of the
    variants ``names`` (A, B)."""
    na, nb = names
    by = {p: sorted((r for r in rows if r["proposal"] == p), key=lambda r: r["seed"])
          for p in names}
    out = [
        f"| metric | {na}: median [Q1, Q3] (max) | {nb}: median [Q1, Q3] (max) | "
        f"paired diff {na} - {nb}: median [Q1, Q3] | {na} better | "
        "signed-rank p |",
        "|---|---|---|---|---|---|",
    ]
    for key, label, better in METRICS:
        a = np.array([r[key] for r in by[na]])
        b = np.array([r[key] for r in by[nb]])
        d = a - b
        if better == "lower":
            wins = int(np.sum(d < 0))
        elif better == "higher":
            wins = int(np.sum(d > 0))
        else:
            wins = int(np.sum(np.abs(a - 3) < np.abs(b - 3)))
        p = wilcoxon_p(a, b) if np.any(d != 0) else 1.0
        out.append(f"| {label} | {_q(a)} ({a.max():.4g}) | {_q(b)} ({b.max():.4g}) | {_q(d)} | "
                   f"{wins}/{d.size} | {p:.2g} |")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--preset", choices=[*sorted(SIM_PRESETS), "none"], default="sparse",
                    help="simulation preset ('none': the default SimConfig, an observation "
                    "every step)")
    ap.add_argument("--world", default="paper")
    ap.add_argument("--route", default="lap")
    ap.add_argument("--seeds", type=int, default=30, help="seeds 0 .. S-1")
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--resampler", default="rsr")
    ap.add_argument("--threshold", type=float, default=None,
                    help="resample when ESS < f N (default: every step)")
    ap.add_argument("--a", default=PROPOSALS[0], help="variant A (module docstring)")
    ap.add_argument("--b", default=PROPOSALS[1], help="variant B (module docstring)")
    ap.add_argument("--seed-start", type=int, default=0, help="first seed")
    ap.add_argument("--out", type=Path, required=True, help="output stem (writes .csv, .md)")
    args = ap.parse_args(argv)
    cfg = SimConfig() if args.preset == "none" else preset_config(args.preset)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    names = (args.a, args.b)
    for name in names:
        variant_params(name)
    for seed in range(args.seed_start, args.seed_start + args.seeds):
        trace = simulate(args.world, args.route, seed=seed, config=cfg)
        for prop in names:
            r = replay(trace, prop, args.particles, args.resampler, args.threshold,
                       seed=10_000 + seed)
            rows.append({"seed": seed, "proposal": prop, **r})
        print(f"seed {seed}: " + ", ".join(
            f"{r['proposal']} {r['rmse_pos']:.3f} m" for r in rows[-2:]), file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.with_suffix(".csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cmd = "PYTHONPATH=$PWD python benchmarks/sparse_proposals.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    r0 = rows[0]
    text = [
        f"# FastSLAM 2.0 proposals on `{args.world}`/`{args.route}`, preset `{args.preset}`",
        "",
        f"{args.seeds} seeds ({args.seed_start}-{args.seed_start + args.seeds - 1}), "
        f"{args.particles} particles, resampler "
        f"`{args.resampler}`, "
        + ("resampling every step" if args.threshold is None
           else f"resampling when ESS < {args.threshold} N")
        + f"; {int(r0['steps'])} control steps, {int(r0['weighing_steps'])} weighing steps "
        f"(first seed). Paired: both variants replay the same trace with the same filter seed.",
        "",
        *summary(rows, names),
        "",
        f"Command (wall time {time.perf_counter() - t0:.0f} s on a shared 2-core machine):",
        "",
        f"    {cmd}",
        "",
        f"Per-run values: `{args.out.with_suffix('.csv').name}`.",
        "",
    ]
    args.out.with_suffix(".md").write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
