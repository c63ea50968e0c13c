"""How far apart two medians of the same FastSLAM 2.0 can be on Bailey's scenario.

Issue 16 compares medians of few runs on few traces: the reference's 12 runs on three of its
traces (3.61 m) against the project's 30 runs on the same three traces (5.54 m). This script
measures how much such medians vary for one filter: it runs ``--filter-seeds`` filter seeds on
each of ``--traces`` simulated traces (``webmap`` world and preset, 100 particles, stratified
resampling when ESS < 0.75 N), for each variant, and then draws (with a fixed generator)
``--draws`` sets of three traces and, on each, the median of 4 runs per trace (12 runs, the
reference's protocol) and of 10 runs per trace (30 runs; filter seeds reused cyclically when
fewer are available). Reported: quantiles of those medians and of the ratio
"median of 30 runs of B / median of 12 runs of A" on the same three traces (what issue 16
measured, 5.54 / 3.61 = 1.53).

    PYTHONPATH=$PWD python benchmarks/sparse_spread.py --traces 12 --filter-seeds 8 \\
        --out docs/results/sparse/webmap_spread

Writes ``OUT.csv`` (one row per run) and ``OUT.md``.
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

from benchmarks.sparse_proposals import replay
from grr_env.simulate import preset_config, simulate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--traces", type=int, default=12, help="trace seeds 0 .. T-1")
    ap.add_argument("--filter-seeds", type=int, default=8)
    ap.add_argument("--variants", default="interval,per_step",
                    help="comma-separated variants (benchmarks/sparse_proposals.py), A first")
    ap.add_argument("--draws", type=int, default=20_000)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    names = args.variants.split(",")
    cfg = preset_config("webmap")
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for ts in range(args.traces):
        trace = simulate("webmap", "loop", seed=ts, config=cfg)
        for fs in range(args.filter_seeds):
            for name in names:
                r = replay(trace, name, 100, "stratified", 0.75, seed=20_000 + 100 * ts + fs)
                rows.append({"trace": ts, "filter_seed": fs, "variant": name,
                             "rmse_pos": r["rmse_pos"], "resamples": r["resamples"]})
        print(f"trace {ts} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.with_suffix(".csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    rmse = {n: np.array([[next(r["rmse_pos"] for r in rows if r["trace"] == t
                                and r["filter_seed"] == s and r["variant"] == n)
                           for s in range(args.filter_seeds)] for t in range(args.traces)])
            for n in names}
    rng = np.random.default_rng(0)
    a, b = names[0], names[-1]
    med12, med30b, ratio = [], [], []
    for _ in range(args.draws):
        tr = rng.choice(args.traces, 3, replace=False)
        sa = rng.permutation(args.filter_seeds)[:4]
        sb = np.resize(rng.permutation(args.filter_seeds), 10)
        m12 = float(np.median(rmse[a][tr][:, sa]))
        m30 = float(np.median(rmse[b][tr][:, sb]))
        med12.append(m12)
        med30b.append(m30)
        ratio.append(m30 / m12)
    q = [5, 25, 50, 75, 95]

    def fmt(v: list[float]) -> str:
        return " / ".join(f"{x:.2f}" for x in np.percentile(v, q))

    lines = [
        "# Spread of medians on Bailey's scenario (`webmap`)",
        "",
        f"{args.traces} traces x {args.filter_seeds} filter seeds per variant; "
        f"{args.draws} draws of three traces.",
        "",
        "| variant | all runs: median [Q1, Q3] (max) | trace medians: min - max |",
        "|---|---|---|",
    ]
    for n in names:
        v = rmse[n]
        tm = np.median(v, axis=1)
        lines.append(f"| {n} | {np.median(v):.2f} [{np.percentile(v, 25):.2f}, "
                     f"{np.percentile(v, 75):.2f}] ({v.max():.1f}) | {tm.min():.2f} - "
                     f"{tm.max():.2f} |")
    lines += [
        "",
        "Quantiles 5 / 25 / 50 / 75 / 95 % over the draws:",
        "",
        "| statistic | quantiles |",
        "|---|---|",
        f"| median of 12 runs of {a} (3 traces x 4) | {fmt(med12)} |",
        f"| median of 30 runs of {b} (3 traces x 10) | {fmt(med30b)} |",
        f"| ratio (30 runs of {b}) / (12 runs of {a}) | {fmt(ratio)} |",
        "",
        f"P(median of 12 runs of {a} <= 3.61 m) = {np.mean(np.array(med12) <= 3.61):.3f}; "
        f"P(ratio >= 1.53) = {np.mean(np.array(ratio) >= 1.53):.3f}.",
        "",
        f"Command (wall time {time.perf_counter() - t0:.0f} s, shared 2-core machine):",
        "",
        "    PYTHONPATH=$PWD python benchmarks/sparse_spread.py " + " ".join(
            shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:])),
        "",
    ]
    args.out.with_suffix(".md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
