"""The regime map: where, if anywhere, GRR acts as often as the paper says, and what it then does.

A grid of paired studies on the paper's world and lap (50 particles, known association)::

    filter      FastSLAM 1.0 / 2.0
    resampling  every step (the paper) / when ESS < N/2
    noise       the default simulation; motion ×3, sensor ×0.2 (the paper's motivating case:
                noisy odometry, an accurate sensor; also in --sweep); and the regime whose RSR
                runs have the paper's weight CV 0.284 (found per filter by
                :func:`grr_env.study.calibrate.calibrate`, every-step resampling)
    base        GRR over RSR (the paper's) / over classic residual resampling

Each point is one :class:`~grr_env.study.config.StudyConfig` (the ``rsr`` runs are shared by
the two bases: a resampler's parameters are not part of the configuration hash). Reported per
point: the mechanism diagnostics of the base scheme's runs (:mod:`grr_env.study.diagnostics`),
GRR's selected count and qualifying share in its own runs, and the paired GRR − RSR and
GRR − base differences of the per-run RMS pose and feature errors (bootstrap 95 % CI,
Wilcoxon p; :mod:`grr_env.study.stats`). Nothing is tuned on GRR: the only search is the
weight-CV calibration, on RSR runs.

Run (records go to ``--records``, resumable; ``--out`` gets ``regimes.md``, ``regimes.csv``
and ``command.txt``)::

    python -m grr_env.study.regimes --runs 20 --workers 2 \\
        --records results/regimes --out docs/results/regimes

Built one filter at a time (``--filters``), the rows of the other filters already in ``--out``
are kept. FastSLAM 1.0 needs ``--calibrate-max 2.83``: its CV reaches 0.284 only near sensor
×3.1, where the simulator draws a negative range near the sensor's 0.2 m minimum in one run of
20 (the trace is then refused); ×2.83 simulates all 20 runs cleanly, so the search stops there
and reports the CV it reached.

Budget: 2 filters × 2 resampling rules × 3 noise regimes × (rsr, grr, residual, grr over
residual) × ``--runs`` runs, plus the calibration (9 × ``--calibrate-runs`` RSR runs per
filter). A full-lap run takes about 1.5-2.5 s on one free core, so ``--runs 20`` is about 1000
filter runs, 30-45 min on 2 shared cores.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from grr_env.study.aggregate import Analysis, per_run_values
from grr_env.study.calibrate import calibrate
from grr_env.study.config import StudyConfig, stable_hash
from grr_env.study.runner import run_study
from grr_env.study.stats import paired_mean_difference
from grr_env.study.store import atomic_write_text
from grr_env.study.sweep import noise_overrides

FILTERS: tuple[str, ...] = ("fastslam1", "fastslam2")
THRESHOLDS: tuple[float | None, ...] = (None, 0.5)
BASES: tuple[str, ...] = ("rsr", "residual")
#: Fixed noise regimes ``(label, motion scale, sensor scale)``; the calibrated one is added.
FIXED_NOISE: tuple[tuple[str, float, float], ...] = (
    ("default", 1.0, 1.0),
    ("motion ×3, sensor ×0.2", 3.0, 0.2),
)
PAPER_WEIGHT_CV = 0.284

DIAG: tuple[str, ...] = (
    "weight_cv",
    "rejection_ratio",
    "groups_all_above_mean",
    "groups_even",
    "groups_qualifying",
    "weight_position_corr",
)
ERRORS: tuple[str, ...] = ("rms_pose_error", "rms_feature_error")

CSV_COLUMNS: tuple[str, ...] = (
    "filter", "resampling", "noise", "motion_scale", "sensor_scale", "base", "metric",
    "of", "kind", "mean", "std", "n", "ci_low", "ci_high", "rel_change", "rel_ci_low",
    "rel_ci_high", "p_value", "config_hash",
)  # fmt: skip


def _resampling(thr: float | None) -> str:
    return "every step" if thr is None else f"ESS < {thr:g} N"


def _study(
    filt: str, thr: float | None, m: float, s: float, base: str, runs: int,
    max_steps: int | None = None,
) -> StudyConfig:
    cfg = StudyConfig(filters=(filt,), runs=runs, resample_threshold=thr, max_steps=max_steps)
    cfg = dataclasses.replace(cfg, sim=noise_overrides(cfg, m, s))
    if base == "rsr":
        return cfg
    return dataclasses.replace(
        cfg, resamplers=("rsr", base, "grr"), resampler_params={"grr": {"base": base}}
    )


def _point_rows(
    cfg: StudyConfig, point: dict[str, Any], base: str, records_dir: Path, analysis: Analysis,
    **run_kw: Any,
) -> list[dict[str, Any]]:
    filt = cfg.filters[0]
    result = run_study(cfg, records_dir, **run_kw)
    vals = {r: per_run_values(result.runs(filt, r), analysis) for r in cfg.resamplers}
    h = cfg.config_hash()
    rows: list[dict[str, Any]] = []

    def value(metric: str, of: str) -> None:
        v = vals[of][metric]
        fin = v[np.isfinite(v)]
        rows.append({
            **point, "base": base, "metric": metric, "of": of, "kind": "value",
            "mean": float(fin.mean()) if fin.size else math.nan,
            "std": float(fin.std(ddof=1)) if fin.size > 1 else math.nan, "n": int(fin.size),
            "config_hash": h,
        })  # fmt: skip

    for metric in DIAG:
        value(metric, base)
    for metric in ("grr_selected", "groups_qualifying", "diverged"):
        value(metric, "grr")
    value("diverged", base)
    for metric in ERRORS:
        value(metric, base)
        value(metric, "grr")
        for ref in dict.fromkeys(("rsr", base)):
            seed = int(stable_hash([cfg.seed, filt, metric, point, base, ref], 8), 16)
            pr = paired_mean_difference(
                vals["grr"][metric], vals[ref][metric], seed=seed, n_boot=analysis.n_boot,
                confidence=analysis.confidence,
            )  # fmt: skip
            rows.append({
                **point, "base": base, "metric": metric, "of": f"grr-{ref}",
                "kind": "paired_difference", "mean": pr.diff, "std": math.nan, "n": pr.n,
                "ci_low": pr.diff_low, "ci_high": pr.diff_high, "rel_change": pr.rel,
                "rel_ci_low": pr.rel_low, "rel_ci_high": pr.rel_high, "p_value": pr.p,
                "config_hash": h,
            })  # fmt: skip
    return rows


def _num(x: Any) -> str:
    if isinstance(x, float):
        return "" if math.isnan(x) else format(x, ".6g")
    return str(x)


def rows_to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The tidy CSV text of the regime rows."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([_num(r.get(c, math.nan)) for c in CSV_COLUMNS])
    return buf.getvalue()


def _pct_ci(r: dict[str, Any] | None) -> str:
    if r is None or not math.isfinite(r["rel_change"]):
        return "–"
    return (
        f"{r['rel_change'] * 100:+.1f}% [{r['rel_ci_low'] * 100:+.1f}, "
        f"{r['rel_ci_high'] * 100:+.1f}] p={r['p_value']:.2g}"
    )


def _f(r: dict[str, Any] | None, digits: int = 3) -> str:
    if r is None or not math.isfinite(r["mean"]):
        return "–"
    return f"{r['mean']:.{digits}f}"


def markdown(
    rows: Sequence[dict[str, Any]], calibrations: Sequence[str], command: str, runs: int
) -> str:
    """``regimes.md``: one line per point (see the module docstring)."""
    by = {(r["filter"], r["resampling"], r["noise"], r["base"], r["metric"], r["of"]): r
          for r in rows}  # fmt: skip
    points = list(dict.fromkeys((r["filter"], r["resampling"], r["noise"], r["base"])
                                for r in rows))  # fmt: skip
    head = (
        "| filter | resampling | noise | base | weight CV | rejection | groups above mean | "
        "groups even | groups qualifying | weight–distance corr | GRR selected / step | "
        "GRR−RSR RMS pose | GRR−base RMS pose | GRR−RSR RMS feature |"
    )
    lines = [
        "# Regime map: GRR's mechanism and its effect",
        "",
        f"Paper world, one lap, 50 particles, known association, {runs} paired runs per point",
        "(seed 0). Diagnostics (weight CV, rejection, group shares, weight–distance Spearman",
        "correlation) are means over runs of the per-run mean over steps, for the *base*",
        "scheme's runs; \"GRR selected\" is GRR's own runs. Differences: per-run RMS error,",
        "paired over seeds, relative change [bootstrap 95% CI] and Wilcoxon p. The paper: weight",
        "CV 0.2841, rejection 0.2394, 6.2 selected of 50 (≈ 12% of depth-2 groups qualifying).",
        "",
        "Calibrated regimes (`grr_env.study.calibrate`, RSR runs, every-step resampling):",
        "",
        *[f"- {c}" for c in calibrations],
        "",
        head,
        "|" + "---|" * (head.count("|") - 1),
    ]
    for p in points:
        filt, res, noise, base = p

        def g(metric: str, of: str, p: tuple[str, str, str, str] = p) -> dict[str, Any] | None:
            return by.get((*p, metric, of))

        lines.append(
            "| " + " | ".join([
                filt, res, noise, base, _f(g("weight_cv", base)), _f(g("rejection_ratio", base)),
                _f(g("groups_all_above_mean", base)), _f(g("groups_even", base)),
                _f(g("groups_qualifying", base)), _f(g("weight_position_corr", base)),
                _f(g("grr_selected", "grr"), 2), _pct_ci(g("rms_pose_error", "grr-rsr")),
                _pct_ci(g("rms_pose_error", f"grr-{base}")),
                _pct_ci(g("rms_feature_error", "grr-rsr")),
            ]) + " |"
        )  # fmt: skip
    lines += ["", "Command:", "", "```", command, "```", ""]
    return "\n".join(lines)


def run_regimes(
    records_dir: str | Path,
    out_dir: str | Path,
    *,
    runs: int = 20,
    calibrate_runs: int = 4,
    filters: Sequence[str] = FILTERS,
    max_steps: int | None = None,
    calibrate_max: float = 4.0,
    analysis: Analysis | None = None,
    command: str = "",
    **run_kw: Any,
) -> list[dict[str, Any]]:
    """Run (or resume) the map for ``filters``; write ``regimes.md``/``regimes.csv`` and add
    the command to ``command.txt``. Rows and calibrations of *other* filters already in
    ``out_dir`` are kept, so the map can be built one filter at a time."""
    a = analysis or Analysis(n_boot=5000)
    rec_root = Path(records_dir)
    out = Path(out_dir)
    rows, cal_lines, commands = _previous(out, filters)
    commands.append(command)
    for filt in filters:
        cal = calibrate(
            StudyConfig(filters=(filt,), resamplers=("rsr",), max_steps=max_steps),
            PAPER_WEIGHT_CV, rec_root / filt,
            runs=calibrate_runs, c_max=calibrate_max, **run_kw,
        )  # fmt: skip
        cal_lines.append(cal.describe())
        print(cal.describe(), file=sys.stderr, flush=True)
        noises = [*FIXED_NOISE, (f"CV-calibrated (motion ×{cal.motion:.3g}, sensor ×"
                                 f"{cal.sensor:.3g})", cal.motion, cal.sensor)]  # fmt: skip
        for thr in THRESHOLDS:
            for label, m, s in noises:
                point = {
                    "filter": filt, "resampling": _resampling(thr), "noise": label,
                    "motion_scale": m, "sensor_scale": s,
                }  # fmt: skip
                for base in BASES:
                    cfg = _study(filt, thr, m, s, base, runs, max_steps)
                    rows += _point_rows(cfg, point, base, rec_root / filt, a, **run_kw)
                    print(f"regimes: {filt}, {point['resampling']}, {label}, {base}: done",
                          file=sys.stderr, flush=True)  # fmt: skip
                # write as we go: a partial map is still a map
                atomic_write_text(out / "regimes.csv", rows_to_csv(rows))
                atomic_write_text(
                    out / "regimes.md", markdown(rows, cal_lines, "\n".join(commands), runs)
                )
    atomic_write_text(out / "command.txt", "\n".join(commands) + "\n")
    return rows


_NUMERIC = {"motion_scale", "sensor_scale", "mean", "std", "ci_low", "ci_high", "rel_change",
            "rel_ci_low", "rel_ci_high", "p_value"}  # fmt: skip


def _previous(
    out: Path, filters: Sequence[str]
) -> tuple[list[dict[str, Any]], list[str], list[str]]:
    """Rows, calibration lines and commands of other filters already in ``out``."""
    rows: list[dict[str, Any]] = []
    cals: list[str] = []
    commands: list[str] = []
    if (out / "regimes.csv").exists():
        for r in csv.DictReader(io.StringIO((out / "regimes.csv").read_text())):
            if r["filter"] in filters:
                continue
            row: dict[str, Any] = dict(r)
            for k in _NUMERIC:
                row[k] = float(r[k]) if r[k] != "" else math.nan
            row["n"] = int(r["n"])
            rows.append(row)
    kept = {r["filter"] for r in rows}
    if (out / "regimes.md").exists():
        for line in (out / "regimes.md").read_text().splitlines():
            if line.startswith("- calibrated noise") and any(f"({f}," in line for f in kept):
                cals.append(line[2:])
    if (out / "command.txt").exists() and kept:
        commands = [c for c in (out / "command.txt").read_text().splitlines() if c]
    return rows, cals, commands


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m grr_env.study.regimes``."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--runs", type=int, default=20, help="paired runs per point")
    p.add_argument("--calibrate-runs", type=int, default=4, help="RSR runs per calibration point")
    p.add_argument("--filters", default=",".join(FILTERS), help="comma-separated filters")
    p.add_argument("--workers", type=int, default=None, help="worker processes")
    p.add_argument("--max-steps", type=int, default=None, help="first steps only (smoke tests)")
    p.add_argument(
        "--calibrate-max", type=float, default=4.0,
        help="upper end of the calibration's noise scale c (sensor xc, motion x1/c)",
    )  # fmt: skip
    p.add_argument("--records", default="results/regimes", help="records folder (resumable)")
    p.add_argument("--out", default="docs/results/regimes", help="where the map is written")
    args = p.parse_args(argv)
    if args.runs < 2 or args.calibrate_runs < 2:
        p.error("--runs and --calibrate-runs must be >= 2")
    command = "python -m grr_env.study.regimes " + " ".join(
        shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:])
    )
    run_regimes(
        args.records, args.out, runs=args.runs, calibrate_runs=args.calibrate_runs,
        filters=tuple(f for f in args.filters.split(",") if f), command=command,
        max_steps=args.max_steps, calibrate_max=args.calibrate_max,
        workers=args.workers, progress=False,
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
