"""Wall time of the comparison study on 1 and on 2 local workers, and the parallel efficiency.

The full study by default: paper world, one lap, FastSLAM 2.0, 50 particles, RSR vs GRR, 50 runs
(100 replays). Each measurement runs into a fresh temporary folder (nothing resumed) and times
:func:`grr_env.study.run_study` — simulation, replays, record writing and process start-up — and
then, once, the summary (statistics and figures). Reported: the median over ``--repeats`` of each
wall time, and ``efficiency = T(1) / (2 T(2))`` (1.0 is perfect scaling on 2 workers).

Run it on a quiet machine (it keeps both cores busy for several minutes)::

    .venv/bin/python benchmarks/bench_study.py                 # the full 50-run study
    .venv/bin/python benchmarks/bench_study.py --runs 10       # a quicker look
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from grr_env.study import StudyConfig, run_study
from grr_env.study.aggregate import Analysis, summarize
from grr_env.study.plots import study_figures
from grr_env.study.report import write_summary


def _time_study(config: StudyConfig, workers: int, out: Path) -> float:
    t0 = time.perf_counter()
    run_study(config, out, workers=workers, progress=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=1, help="repetitions per worker count")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    config = StudyConfig(runs=args.runs, particles=args.particles, max_steps=args.max_steps)
    config.validate_names()

    times: dict[int, list[float]] = {w: [] for w in args.workers}
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        k = 0
        for rep in range(args.repeats):
            for w in args.workers:
                k += 1
                t = _time_study(config, w, Path(tmp) / f"m{k}")
                times[w].append(t)
                print(f"repeat {rep + 1}: {w} worker(s): {t:.1f} s", flush=True)
        d = Path(tmp) / f"m{k}"
        result = run_study(config, d, workers=1, progress=False)  # all on disk: loads only
        t0 = time.perf_counter()
        analysis = Analysis()
        rows = summarize(config, result.records, analysis)
        figs = study_figures(config, result.records, Path(d), analysis)
        write_summary(d, config, rows, analysis, figs)
        t_summary = time.perf_counter() - t0
    med = {w: statistics.median(v) for w, v in times.items()}

    n_replays = args.runs * len(config.resamplers)
    report: dict[str, object] = {
        "runs": args.runs,
        "replays": n_replays,
        "particles": args.particles,
        "max_steps": args.max_steps,
        "repeats": args.repeats,
        "median_wall_s": med,
        "per_replay_s": {w: t / n_replays for w, t in med.items()},
        "summary_and_figures_s": t_summary,
    }
    if 1 in med and 2 in med:
        report["speedup_2_workers"] = med[1] / med[2]
        report["parallel_efficiency_2_workers"] = med[1] / (2 * med[2])
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
