"""Filters at scale (issue 15): step time and memory against map size and particle count.

    .venv/bin/python benchmarks/bench_scale.py               # grid + GRR/RSR, writes docs/
    .venv/bin/python benchmarks/bench_scale.py --quick       # fewer steps (smoke run)
    .venv/bin/python benchmarks/bench_scale.py --blocks      # only the block sweep, B = 1 ... 64
    .venv/bin/python benchmarks/bench_scale.py --blocks-by-size  # B = 4, 8, 16 against F
    .venv/bin/python benchmarks/bench_scale.py --plot-only   # redraw docs/scale.png
    .venv/bin/python benchmarks/bench_scale.py --ml          # ML association, store vs dense

FastSLAM 2.0 (RSR, resampling every step) on the steady-state scenario of
``benchmarks/bench_filter.py``: ``F`` landmarks on a ring of 1-5 m around a robot driving a
small circle; the whole map is mapped first (untimed: ``MAP_CHUNK`` new landmarks per step
together with ``N_OBS`` already mapped ones, so the weights differ and resampling prunes
lineages as in an exploring run), then every timed step observes the same number of
landmarks (10, drawn at random from all ``F``). All cases live in one process and are stepped
**interleaved** (one round = a few steps of every case, repeated), so they see the same machine
load; each step is timed with ``perf_counter``; the tables give the median and the IQR over all
timed steps.

Memory: the landmark store's allocated bytes (pool, block tables, free list) and the bytes of
the blocks some particle references (``live``), against the dense layout the filter had before
(``N × F × 48`` bytes: ``(N, F, 2)`` means + ``(N, F, 2, 2)`` covariances).

ML association (``--ml``): FastSLAM 2.0 with maximum-likelihood association (no identities in
the observations), N = 100, on a world of ``F`` = 50 / 500 / 5,000 landmarks (a jittered 2 m
grid, so the association is unambiguous, and a precise sensor, :data:`R_ML`); the maps are built
first as above (every particle's map grows to about ``F``), then every timed step observes 10
landmarks drawn from all ``F``. The filters of today (maps in the shared block store) and of
the commit before (``--ml-baseline``, default ``aa572f7``: dense ``(N, C, ...)`` maps copied at
every resampling, loaded from ``git archive`` as the package ``filters_before``) run in **one
process**, stepped interleaved on the same scans; their beliefs are checked to be equal bit for
bit. A column splits the step: the ML scoring kernel (``kernels_ml.associate``) timed alone on
the filter's final state. Two observation models: ``local`` (the 10 drawn within
:data:`SENSOR_RANGE` of the robot) and ``any range`` (drawn from the whole map).

GRR vs RSR: FastSLAM 2.0, N = 50, F = 50, 10 observed, the two filters stepped alternately on
the same observation sequence; the ratio of the median step times, over several rounds (the
median ratio and its range over rounds).
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import os
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import filters
from filters.motion import bicycle_step, wrap_angle

sys.path.insert(0, str(Path(__file__).parent))
from bench_filter import Q, R

MAP_CHUNK = 200
N_OBS = 10
DENSE_BYTES_PER_LANDMARK = 6 * 8


#: ML association scenario: a precise sensor (0.02 m, 0.1 deg) and gentle control noise, so that
#: on a 2 m grid every observation has one plausible landmark even at 80 m range.
R_ML = np.diag([0.02**2, np.deg2rad(0.1) ** 2])
Q_ML = Q / 100.0
GRID_SPACING = 2.0
#: the grid world is mapped tile by tile (an explored world: landmarks created together lie
#: together); 10 m tiles hold 25 landmarks, not a multiple of the store's 16-landmark blocks
TILE = 10.0
#: ``--ml`` local sensor: every timed step observes ``N_OBS`` landmarks within this range [m]
SENSOR_RANGE = 10.0


def grid_landmarks(f: int, rng: np.random.Generator) -> np.ndarray:
    """``(f, 2)`` landmarks: the ``f`` points of a 2 m grid nearest the origin (beyond 1 m),
    each jittered by up to 0.2 m, in the order of the :data:`TILE` tiles they fall in."""
    side = int(np.ceil(np.sqrt(f))) + 4
    ax = (np.arange(side) - side // 2) * GRID_SPACING
    pts = np.stack(np.meshgrid(ax, ax), axis=-1).reshape(-1, 2) + GRID_SPACING / 2
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1.0]
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")[:f]]
    tile = np.floor(pts / TILE)
    pts = pts[np.lexsort((tile[:, 0], tile[:, 1]))]
    return pts + rng.uniform(-0.2, 0.2, pts.shape)


class Scenario:
    """Landmarks, the mapping scans and ``steps`` timed scans of ``n_obs`` observations
    (``layout="ring"``: ``f`` landmarks on a ring of 1-5 m; ``"grid"``: :func:`grid_landmarks`),
    observed with noise standard deviations ``sigma`` (range [m], bearing [rad]); the timed
    scans draw from all landmarks, or with ``sensor_range`` from those within it of the pose
    (the ``n_obs`` nearest if fewer)."""

    def __init__(
        self, f: int, steps: int, seed: int = 0, layout: str = "ring",
        sigma: tuple[float, float] = (0.05, 0.017), sensor_range: float | None = None,
        n_obs: int = N_OBS,
    ) -> None:
        rng = np.random.default_rng(seed)
        self.sigma = sigma
        if layout == "grid":
            self.lms = grid_landmarks(f, rng)
        else:
            ang = rng.uniform(0, 2 * np.pi, f)
            rad = rng.uniform(1.0, 5.0, f)
            self.lms = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        self.u = np.array([0.5, 0.1])
        pose = np.zeros(3)
        self.mapping = []
        # The ring's mapping scans are seen one step behind the filter's pose (as recorded in
        # docs/scale.md; harmless with known association); the grid's from the filter's pose,
        # so that ML association recognises every mapped landmark.
        lag = layout != "grid"
        for i in range(0, f, MAP_CHUNK):
            new = np.arange(i, min(i + MAP_CHUNK, f))
            old = rng.choice(i, min(n_obs, i), replace=False) if i else new[:0]
            if not lag:
                pose = bicycle_step(pose, self.u, 0.1, 0.5)
            self.mapping.append(self._scan(np.concatenate([old, new]), pose, rng))
            if lag:
                pose = bicycle_step(pose, self.u, 0.1, 0.5)
        self.scans = []
        for _ in range(steps):
            pose = bicycle_step(pose, self.u, 0.1, 0.5)
            pool = np.arange(f)
            if sensor_range is not None:
                dist = np.hypot(*(self.lms - pose[:2]).T)
                pool = np.flatnonzero(dist <= sensor_range)
                if pool.size < n_obs:
                    pool = np.argsort(dist)[:n_obs]
            self.scans.append(self._scan(rng.choice(pool, n_obs, replace=False), pose, rng))

    def _scan(self, ids: np.ndarray, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        d = self.lms[ids] - pose[:2]
        r = np.hypot(d[:, 0], d[:, 1]) + rng.normal(0, self.sigma[0], ids.size)
        b = wrap_angle(
            np.arctan2(d[:, 1], d[:, 0]) - pose[2] + rng.normal(0, self.sigma[1], ids.size)
        )
        return np.column_stack([ids, r, b])


class Case:
    """One filter on one scenario, stepped a few steps at a time."""

    def __init__(
        self, name: str, n: int, f: int, steps: int, resampler: str = "rsr",
        block: int | None = None, scenario: Scenario | None = None,
        package: ModuleType = filters, label: dict[str, Any] | None = None, **make: Any,
    ) -> None:
        self.label = dict(filter=name, resampler=resampler, N=n, F=f, block=block, **(label or {}))
        self.sc = scenario or Scenario(f, steps)
        kw: dict[str, Any] = {} if block is None else {"landmark_block": block}
        kw = {"n_landmarks": f, "control_cov": Q, "obs_cov": R, **kw, **make}
        self.flt = package.make(
            name, resampler=resampler, n_particles=n, seed=1, wheelbase=0.5, **kw
        )
        self.flt.reset(np.zeros(3))
        for z in self.sc.mapping:
            self.flt.step(self.sc.u, z, 0.1)
        self.t = 0
        self.times: list[float] = []

    def run(self, k: int, timed: bool = True) -> None:
        for _ in range(k):
            z = self.sc.scans[self.t % len(self.sc.scans)]
            self.t += 1
            t0 = time.perf_counter()
            self.flt.step(self.sc.u, z, 0.1)
            if timed:
                self.times.append(time.perf_counter() - t0)

    def row(self) -> dict[str, Any]:
        ts = np.asarray(self.times) * 1e3
        st = getattr(self.flt, "_store", None)
        n, f = self.label["N"], self.label["F"]
        out: dict[str, Any] = dict(self.label)
        q1, med, q3 = np.percentile(ts, [25, 50, 75])
        out.update(median_ms=med, q1_ms=q1, q3_ms=q3, steps=int(ts.size))
        out["dense_mb"] = n * f * DENSE_BYTES_PER_LANDMARK / 1e6
        if st is not None:
            live = st.live_blocks()
            out["store_mb"] = st.memory_bytes() / 1e6
            out["peak_mb"] = st.peak_bytes / 1e6
            out["live_mb"] = (live * st.block * DENSE_BYTES_PER_LANDMARK + st.table.nbytes) / 1e6
            out["block"] = st.block
        return out


def load_baseline(rev: str) -> ModuleType:
    """The ``filters`` package of commit ``rev`` (``git archive``), importable alongside today's
    as ``filters_before`` (its imports of ``filters`` rewritten); kept in the temp directory so
    that numba's cache is reused between runs."""
    root = Path(__file__).resolve().parent.parent
    base = Path(tempfile.gettempdir()) / f"grr_slam_filters_{rev}"
    dst = base / "filters_before"
    if not dst.exists():
        data = subprocess.run(
            ["git", "-C", str(root), "archive", rev, "filters"], check=True, capture_output=True
        ).stdout
        base.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tf:
            tf.extractall(base, filter="data")
        pat = re.compile(r"^(\s*(?:from|import)\s+)filters\b", re.M)
        for py in (base / "filters").glob("*.py"):
            py.write_text(pat.sub(r"\1filters_before", py.read_text()))
        (base / "filters").rename(dst)
    sys.path.insert(0, str(base))
    return importlib.import_module("filters_before")


def _kernel_ms(fn: Any, args: tuple[Any, ...], repeats: int) -> float:
    """Median wall time [ms] of ``fn(*args)`` over ``repeats`` calls (after one warm call)."""
    fn(*args)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def ml_series(rounds: int, per_round: int, baseline: str, sizes: tuple[int, ...]) -> list[Any]:
    """ML association, N = 100: the store filter and the dense filter of ``baseline``
    interleaved in this process on the same grid scenarios (module docstring); rows of step
    time, memory and the scoring kernel's time alone."""
    before = load_baseline(baseline)
    sigma = (float(np.sqrt(R_ML[0, 0])), float(np.sqrt(R_ML[1, 1])))
    cases = []
    for sensor in ("local", "any range"):
        for f in sizes:
            sc = Scenario(
                f, rounds * per_round + 20, seed=3, layout="grid", sigma=sigma,
                sensor_range=SENSOR_RANGE if sensor == "local" else None,
            )
            for pkg, maps in ((filters, "store"), (before, "dense")):
                cases.append(Case(
                    "fastslam2", 100, f, 0, scenario=sc, package=pkg,
                    label={"maps": maps, "observed": sensor}, association="ml",
                    n_landmarks=64, control_cov=Q_ML, obs_cov=R_ML,
                ))  # fmt: skip
    interleaved(cases, rounds, per_round)
    rows = []
    for new, old in zip(cases[::2], cases[1::2], strict=True):
        a, b = new.flt.belief(), old.flt.belief()
        for name in ("pose_mean", "weights", "landmark_counts", "landmark_means"):
            if not np.array_equal(getattr(a, name), getattr(b, name)):
                raise AssertionError(f"{new.label}: store and dense beliefs differ")
        for c, km in ((new, filters.kernels_ml), (old, before.kernels_ml)):
            r = c.row()
            flt = c.flt
            n, cap = flt.n_particles, flt.capacity
            r.update(
                capacity=cap, map_mean=float(flt.landmark_counts.mean()),
                ints_mb=(flt.landmark_keys.nbytes + flt.visibility_counters.nbytes) / 1e6,
            )
            z = np.ascontiguousarray(c.sc.scans[(c.t - 1) % len(c.sc.scans)][:, 1:])
            pv = np.tile(np.diag(np.diag(Q_ML)[[0, 0, 1]]) * 1e-2, (n, 1, 1))
            maps: tuple[Any, ...]
            if r["maps"] == "store":
                st = flt._store
                maps = (st.table[0], st.pool_mean, st.pool_cov, st.block)
                extra: tuple[Any, ...] = flt._block_summaries()
            else:
                r["store_mb"] = (flt._lm_mean.nbytes + flt._lm_cov.nbytes) / 1e6
                r["peak_mb"] = r["live_mb"] = float("nan")
                maps = (flt._lm_mean, flt._lm_cov)
                extra = ()
            args = (flt._poses, pv, True, *maps, flt._counts, z, R_ML, float(flt.params.gate),
                    flt._log_p0, *extra)  # fmt: skip
            r["associate_ms"] = _kernel_ms(km.associate, args, 50)
            rows.append(r)
    return rows


def _ml_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| observed | F | maps | map size (C) | step median [ms] | IQR [ms] "
        "| of which scoring [ms] | map floats [MB] (peak) | live [MB] | keys+counters [MB] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['observed']} | {r['F']:,} | {r['maps']} | "
            f"{r['map_mean']:.0f} ({r['capacity']}) | "
            f"{r['median_ms']:.3f} | {r['q1_ms']:.3f}-{r['q3_ms']:.3f} | "
            f"{r['associate_ms']:.3f} | {r['store_mb']:.1f} ({r['peak_mb']:.1f}) | "
            f"{r['live_mb']:.2f} | {r['ints_mb']:.1f} |"
        )
    return "\n".join(lines)


def interleaved(cases: list[Case], rounds: int, per_round: int, warm: int = 10) -> None:
    for c in cases:
        c.run(warm, timed=False)
    for _ in range(rounds):
        for c in cases:
            c.run(per_round)


def grr_vs_rsr(steps: int, rounds: int) -> dict[str, Any]:
    """Alternate steps of an RSR and a GRR filter on the same scans; ratio per round."""
    sc = Scenario(50, steps, seed=2)
    rsr = Case("fastslam2", 50, 50, steps, "rsr", scenario=sc)
    grr = Case("fastslam2", 50, 50, steps, "grr", scenario=sc)
    ratios = []
    for _ in range(rounds):
        rsr.times, grr.times = [], []
        for _ in range(steps):
            rsr.run(1)
            grr.run(1)
        ratios.append(np.median(grr.times) / np.median(rsr.times))
    return {
        "rsr_ms": float(np.median(rsr.times) * 1e3),
        "grr_ms": float(np.median(grr.times) * 1e3),
        "ratio_median": float(np.median(ratios)),
        "ratio_min": float(np.min(ratios)),
        "ratio_max": float(np.max(ratios)),
        "rounds": rounds,
        "steps_per_round": steps,
    }


def _table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| N | F | B | step median [ms] | IQR [ms] | store allocated [MB] (peak) | live [MB] "
        "| dense [MB] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['N']} | {r['F']:,} | {r.get('block', '-')} | {r['median_ms']:.3f} | "
            f"{r['q1_ms']:.3f}-{r['q3_ms']:.3f} | {r.get('store_mb', float('nan')):.1f} "
            f"({r.get('peak_mb', float('nan')):.1f}) | "
            f"{r.get('live_mb', float('nan')):.2f} | {r['dense_mb']:.1f} |"
        )
    return "\n".join(lines)


def _blocks_by_size_table(rows: list[dict[str, Any]]) -> str:
    """Markdown: step median per (observed, F) and B, the fastest in bold."""
    lines = ["| observed | F | B = 4 [µs] | B = 8 [µs] | B = 16 [µs] |", "|---|---|---|---|---|"]
    for m, f in sorted({(r["observed"], r["F"]) for r in rows}):
        by = {r["block"]: r["median_ms"] * 1e3 for r in rows if (r["observed"], r["F"]) == (m, f)}
        best = min(by.values())
        cells = [f"**{by[b]:.1f}**" if by[b] == best else f"{by[b]:.1f}" for b in (4, 8, 16)]
        lines.append(f"| {m} | {f:,} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for n in sorted({r["N"] for r in rows}):
        rs = sorted((r for r in rows if r["N"] == n), key=lambda r: r["F"])
        fs = [r["F"] for r in rs]
        line = a.errorbar(
            fs, [r["median_ms"] for r in rs],
            yerr=[[r["median_ms"] - r["q1_ms"] for r in rs],
                  [r["q3_ms"] - r["median_ms"] for r in rs]],
            marker="o", capsize=3, label=f"N = {n}",
        )  # fmt: skip
        nan = float("nan")
        col = line[0].get_color()
        b.plot(fs, [r.get("live_mb", nan) for r in rs], marker="o", color=col,
               label=f"N = {n}: live blocks")
        b.plot(fs, [r.get("store_mb", nan) for r in rs], ls=":", marker=".", color=col,
               label=f"N = {n}: allocated")
        b.plot(fs, [r["dense_mb"] for r in rs], ls="--", color="grey", alpha=0.5)
    a.set(xscale="log", yscale="log", xlabel="landmarks F", ylabel="step time [ms] (median, IQR)",
          title=f"FastSLAM 2.0 + RSR, {N_OBS} observed per step")
    b.set(xscale="log", yscale="log", xlabel="landmarks F", ylabel="map memory [MB]",
          title="landmark store (dashed grey: dense N x F x 48 B)")
    a.legend()
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--blocks", action="store_true", help="only the block-size sweep")
    ap.add_argument("--blocks-by-size", action="store_true",
                    help="only the block grid N = 50, 2 / 10 observed, B = 4 / 8 / 16")
    ap.add_argument("--out", default="docs", help="directory for scale.json / scale.png")
    ap.add_argument("--max-n-f", type=float, default=5e7, help="skip cases with N*F above this")
    ap.add_argument("--plot-only", action="store_true", help="redraw scale.png from scale.json")
    ap.add_argument("--ml", action="store_true", help="only the ML association series")
    ap.add_argument("--ml-baseline", default="aa572f7",
                    help="commit whose dense ML maps are measured against (git archive)")
    args = ap.parse_args()
    if args.plot_only:
        _plot(json.loads((Path(args.out) / "scale.json").read_text())["rows"],
              Path(args.out) / "scale.png")
        return
    rounds, per_round = (3, 10) if args.quick else (10, 20)
    print(f"cores visible: {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")
    out = Path(args.out)
    if args.ml:
        sizes = (50, 500) if args.quick else (50, 500, 5000)
        rows = ml_series(rounds, per_round, args.ml_baseline, sizes)
        print(_ml_table(rows))
        by = {(r["observed"], r["F"], r["maps"]): r for r in rows}
        ratios = {}
        for o in ("local", "any range"):
            for maps in ("store", "dense"):
                for f in sizes[1:]:
                    ratios[f"{o}: {maps} F{f} / F{sizes[0]}"] = (
                        by[(o, f, maps)]["median_ms"] / by[(o, sizes[0], maps)]["median_ms"]
                    )
            for f in sizes:
                ratios[f"{o}: dense / store at F{f}"] = (
                    by[(o, f, "dense")]["median_ms"] / by[(o, f, "store")]["median_ms"]
                )
        print(json.dumps(ratios, indent=1))
        out.mkdir(parents=True, exist_ok=True)
        (out / "scale_ml.json").write_text(json.dumps({"rows": rows, "ratios": ratios}, indent=1))
        return
    if args.blocks_by_size:
        grid = []
        for n_obs in (2, 10):
            for f in (50, 500, 5000, 50000):
                sc = Scenario(f, rounds * per_round, n_obs=n_obs)
                grid += [
                    Case("fastslam2", 50, f, 0, block=b, scenario=sc, label={"observed": n_obs})
                    for b in (4, 8, 16)
                ]
        interleaved(grid, rounds, per_round)
        rows = [c.row() for c in grid]
        print(_blocks_by_size_table(rows))
        out.mkdir(parents=True, exist_ok=True)
        (out / "scale_blocks_by_size.json").write_text(json.dumps(rows, indent=1))
        return
    if args.blocks:
        sweep = []
        for f in (50, 5000, 50000):
            sc = Scenario(f, rounds * per_round)
            sweep += [
                Case("fastslam2", 100, f, 0, block=b, scenario=sc)
                for b in (1, 2, 4, 8, 16, 32, 64)
            ]
        interleaved(sweep, rounds, per_round)
        rows = [c.row() for c in sweep]
        print(_table(rows))
        (out / "scale_blocks.json").write_text(json.dumps(rows, indent=1))
        return
    cases = [
        Case("fastslam2", n, f, rounds * per_round)
        for n in (10, 100, 1000)
        for f in (50, 500, 5000, 50000)
        if n * f <= args.max_n_f
    ]
    t0 = time.perf_counter()
    interleaved(cases, rounds, per_round)
    rows = [c.row() for c in cases]
    print(_table(rows))
    print(f"({time.perf_counter() - t0:.0f} s)")
    by = {(r["N"], r["F"]): r for r in rows}
    goals: dict[str, Any] = {}
    if (100, 50) in by and (100, 5000) in by:
        goals["F5000_over_F50_N100"] = by[(100, 5000)]["median_ms"] / by[(100, 50)]["median_ms"]
    if (100, 50000) in by:
        keys = ("median_ms", "store_mb", "peak_mb", "live_mb", "dense_mb")
        goals["F50000_N100"] = {k: by[(100, 50000)].get(k) for k in keys}
    g = grr_vs_rsr(200 if args.quick else 400, 3 if args.quick else 9)
    goals["grr_over_rsr_N50_F50"] = g
    print(json.dumps(goals, indent=1))
    out.mkdir(parents=True, exist_ok=True)
    (out / "scale.json").write_text(json.dumps({"rows": rows, "goals": goals}, indent=1))
    _plot(rows, out / "scale.png")
    print(f"wrote {out / 'scale.json'} and {out / 'scale.png'}")


if __name__ == "__main__":
    main()
