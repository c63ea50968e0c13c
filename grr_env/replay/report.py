"""Summaries of replays: one robot's ``summary.md``/``.csv``, the combined table over robots,
the path figures and the TUM export.

Cells are the median [25 %, 75 %] over the filter seeds of one robot. A run whose filter
diverged is an outcome, not a number: it is counted in the *diverged runs* row, excluded from
every other cell (its RMS over the few steps before divergence is never shown), and named on
stderr by the CLI. Every noise model fitted to ground truth is labelled *(oracle)*.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from grr_env import metrics
from grr_env.study.aggregate import Analysis, Row
from grr_env.study.report import summary_markdown
from grr_env.study.stats import paired_mean_difference
from grr_env.study.store import Record
from grr_env.trace import Trace

if TYPE_CHECKING:
    from grr_env.replay.runner import ReplayConfig, RobotReplay
    from grr_env.study.runner import StudyResult

FloatArray = NDArray[np.float64]

#: The headline metrics: (metric name, label, unit) of the summaries and the combined table.
#: ``pose_rms_ratio_dr`` (pose RMS / dead reckoning's), ``gate_rejected`` (fraction of the
#: tested sightings the gate rejected) and ``diverged`` (0/1 per run) are the replay's own.
HEADLINE: tuple[tuple[str, str, str], ...] = (
    ("rms_pose_error", "pose RMS", "m"),
    ("pose_rms_ratio_dr", "pose RMS / dead reckoning's", ""),
    ("final_feature_error", "landmark RMS at the end", "m"),
    ("rms_feature_error", "landmark RMS over time", "m"),
    ("median_nees", "pose NEES (median over steps)", ""),
    ("nees_optimistic_fraction", "steps with NEES above the χ²(3) 97.5% bound", ""),
    ("gate_rejected", "sightings rejected by the χ² gate (fraction of tested)", ""),
    ("grr_selected", "GRR-selected particles per step", ""),
    ("diverged", "diverged runs (count)", ""),
)
#: χ²(2) 95 % quantile: the landmark covariance ellipses drawn enclose 95 %.
_CHI2_2_95: float = 5.991464547107979
#: χ²(3) 95 % quantile, the bound the median pose NEES is compared with.
CHI2_3_95: float = 7.814727903251178


def run_values(rr: RobotReplay, filt: str, res: str, name: str) -> FloatArray:
    """Per-run values of a headline metric (NaN for diverged runs, except ``diverged``)."""
    if name == "diverged":
        n = len(rr.result.records[(filt, res)])
        out = np.zeros(n)
        out[np.asarray(rr.diverged.get((filt, res), []), dtype=np.intp)] = 1.0
        return out
    if name == "pose_rms_ratio_dr":
        dr = rr.dr_values.get("rms_pose_error", float("nan"))
        return np.asarray(rr.per_run[(filt, res)]["rms_pose_error"], dtype=np.float64) / dr
    if name == "gate_rejected":
        recs = rr.result.records[(filt, res)]
        vals = np.array([
            float(np.asarray(r["gate_rejected"])) / max(float(np.asarray(r["gate_tested"])), 1.0)
            if "gate_rejected" in r else np.nan for r in recs
        ])  # fmt: skip
        vals[np.asarray(rr.diverged.get((filt, res), []), dtype=np.intp)] = np.nan
        return vals
    return np.asarray(rr.per_run[(filt, res)][name], dtype=np.float64)


def _dr_value(rr: RobotReplay, name: str) -> float:
    if name == "pose_rms_ratio_dr":
        return 1.0
    return float(rr.dr_values.get(name, float("nan")))


def _q(values: FloatArray) -> tuple[float, float, float, int]:
    """(median, 25 %, 75 % quantiles, count) of the finite values."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not v.size:
        return float("nan"), float("nan"), float("nan"), 0
    lo, med, hi = np.quantile(v, [0.25, 0.5, 0.75])
    return float(med), float(lo), float(hi), int(v.size)


def _fmt(x: float, digits: int = 3) -> str:
    if not math.isfinite(x):
        return "–"
    ax = abs(x)
    if ax != 0 and (ax < 1e-3 or ax >= 1e4):
        return f"{x:.2e}"
    if ax >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}f}"


def _median_cell(values: FloatArray) -> str:
    med, lo, hi, n = _q(values)
    if n == 0:
        return "–"
    if n == 1:
        return _fmt(med)
    return f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]"


def _paired_cell(row: Row | None) -> str:
    if row is None or not math.isfinite(row.mean):
        return "–"
    p = "–" if not math.isfinite(row.p_value) else f"{row.p_value:.2g}"
    return (
        f"{_fmt(row.mean)} [{_fmt(row.ci_low)}, {_fmt(row.ci_high)}], "
        f"{row.rel_change * 100:+.1f}%, p={p}"
    )


def headline_table(rr: RobotReplay, filt: str) -> list[str]:
    """Markdown lines: the headline metrics, median [IQR] over seeds per resampler, dead
    reckoning, and each resampler's paired difference against the baseline."""
    config = rr.config
    base = config.baseline
    order = [base] + [r for r in config.resamplers if r != base]
    others = order[1:]
    head = ["metric"] + [f"{r.upper()}" for r in order] + ["dead reckoning"]
    head += [f"{o.upper()}−{base.upper()} [95% CI], change, p" for o in others]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    paired = {
        (r.metric, r.resampler): r
        for r in rr.rows
        if r.filter == filt and r.kind == "paired_difference"
    }
    for name, label, unit in HEADLINE:
        cells = [f"{label}" + (f" [{unit}]" if unit else "")]
        for res in order:
            v = run_values(rr, filt, res, name)
            if name == "diverged":
                cells.append(f"{int(v.sum())} of {v.size}")
            else:
                cells.append(_median_cell(v))
        cells.append(_fmt(_dr_value(rr, name)) if name not in ("diverged", "gate_rejected",
                     "grr_selected") else "–")  # fmt: skip
        for o in others:
            cells.append(_paired_cell(paired.get((name, f"{o}-{base}"))))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


_DIAG_LABELS: tuple[tuple[str, str], ...] = (
    ("steps", "steps replayed"),
    ("obs_steps", "fraction of steps with a sighting of a mapped landmark"),
    ("uniform_steps", "fraction of steps with all weights equal"),
    ("uniform_obs_steps", "… of the steps with such a sighting"),
    ("groups", "GRR groups per step"),
    ("above_mean_obs", "particles above the weight floor, steps with sightings"),
    ("above_mean_no_obs", "particles above the weight floor, steps without"),
    ("groups_floor_obs", "groups with every member above the floor, steps with sightings"),
    ("groups_even_obs", "groups passing the evenness test, steps with sightings"),
    ("groups_both_obs", "qualifying groups (both), steps with sightings"),
    ("groups_floor_no_obs", "groups with every member above the floor, steps without"),
    ("groups_both_no_obs", "qualifying groups (both), steps without"),
    ("median_min_unevenness", "median unevenness (max−min)/max of the floor-passing groups"),
    ("floor_passing_steps", "steps with a floor-passing group"),
    ("selection_steps", "steps where GRR selected particles"),
    ("selected_when_selecting", "particles selected at those steps"),
    ("selected_obs", "GRR-selected particles per step, steps with sightings"),
    ("selected_no_obs", "GRR-selected particles per step, steps without"),
)


_DIAG_COUNTS: frozenset[str] = frozenset({"steps", "floor_passing_steps", "selection_steps"})


def _diag_value(key: str, value: float) -> str:
    return str(int(value)) if key in _DIAG_COUNTS and math.isfinite(value) else _fmt(value)


def resampling_text(threshold: float | None) -> str:
    """When the filter resamples: ``"resampling every step"`` (``None``, the paper's setting)
    or ``"resampling when ESS < f N"``."""
    if threshold is None:
        return "resampling every step"
    return f"resampling when ESS < {threshold:g} N"


def noise_line(config: ReplayConfig, trace: Trace) -> str:
    """One sentence naming the noise model, its numbers, and whether it is an oracle."""
    m = trace.model
    oracle = " **(oracle: fitted to ground truth)**" if m.get("noise_oracle") else ""
    psd = m.get("control_psd", [float("nan")] * 2)
    r = np.sqrt(np.diag(np.asarray(m["obs_cov"], dtype=np.float64)))
    rng = (
        f"range σ = {float(m.get('range_sigma', r[0])) * 100:.3g} % of the range"
        if m.get("range_noise") == "proportional"
        else f"range σ = {r[0]:.4g} m"
    )
    return (
        f"Noise model `--noise {config.noise}`{oracle}: {m.get('noise_source', '?')}; odometry "
        f"σ_v = {math.sqrt(psd[0]):.4g} m/s·√s, σ_ω = {math.sqrt(psd[1]):.4g} rad/s·√s, "
        f"{rng}, bearing σ = {r[1]:.4g} rad."
    )


def data_line(trace: Trace) -> str:
    """What was dropped, rejected and cut on the way from the log to the trace."""
    m = trace.meta
    rej = m.get("rejected", {})
    parts = [f"{m.get('sightings_kept')} sightings kept"]
    if "sightings_robot" in m:
        parts.append(f"{m['sightings_robot']} of other robots dropped")
    if "sightings_unknown_barcode" in m:
        parts.append(f"{m['sightings_unknown_barcode']} of unknown (misread) barcodes dropped")
    if "sightings_unknown_id" in m:
        parts.append(f"{m['sightings_unknown_id']} of unknown landmark ids dropped")
    parts.append(f"{m.get('sightings_outside_window', 0)} outside the steps")
    parts.append(
        f"{m.get('rejected_total', 0)} physically impossible rows rejected"
        + (f" ({', '.join(f'{k} {v}' for k, v in rej.items() if v)})" if any(rej.values()) else "")
    )
    parts.append(f"{m.get('odometry_repeated_times', 0)} repeated odometry times")
    parts.append(
        f"{m.get('timing_gaps', 0)} timing gaps longer than {m.get('gap_factor')} median steps "
        f"cut into {m.get('gap_substeps', 0)} extra steps (longest {m.get('longest_gap', 0):.2f} s)"
    )
    return "Data: " + "; ".join(parts) + "."


def _assignment_text(assign: str, meta: dict[str, Any] | None = None) -> str:
    """How the sightings were attached to the steps (``--assign``), with the trace's counts."""
    if assign == "exact":
        cuts = f", {meta['sighting_cuts']} cut points" if meta and "sighting_cuts" in meta else ""
        return f"fused at their own time (`--assign exact`{cuts})"
    lag = f", mean lag {meta['obs_lag_mean']:.3f} s" if meta and "obs_lag_mean" in meta else ""
    return f"attached to the step `{assign}`{lag}"


def robot_markdown(rr: RobotReplay, analysis: Analysis) -> str:
    """The text of one robot's ``summary.md``: headline, GRR diagnostics, the harness's tables."""
    config, trace = rr.config, rr.trace
    m = trace.meta
    t_steps = len(trace) if config.max_steps is None else min(len(trace), config.max_steps)
    out = [
        f"# Replay: {m.get('dataset', Path(config.dataset).name)}, {config.label}",
        "",
        f"{t_steps} filter steps over {float(trace.times[t_steps]):.1f} s (downsample "
        f"{config.downsample}: median step {float(np.median(trace.dt)):.3f} s; sightings "
        f"{_assignment_text(config.assign, m)}), "
        f"{int(trace.obs_offsets[t_steps])} landmark sightings; {config.particles} particles, "
        f"{resampling_text(config.resample_threshold)}, {config.runs} filter seeds (study seed "
        f"{config.seed}), filters "
        f"{', '.join(config.filters)}, resamplers {', '.join(config.resamplers)} (baseline "
        f"`{config.baseline}`), configuration hash `{config.config_hash()}`.",
        noise_line(config, trace),
        f"Innovation gate: {'off' if config.gate is None else f'χ²(2) {config.gate}'}"
        + (", outliers clipped onto the gate (Huber)" if config.outlier_inflation else "")
        + ".",
        data_line(trace),
    ]
    if m.get("rejected_rows"):
        out += ["", "Rejected rows (first ones):", ""]
        out += [f"- `{line}`" for line in m["rejected_rows"]]
    for (filt, res), bad in rr.diverged.items():
        if bad:
            n = len(rr.result.records[(filt, res)])
            out += ["", f"**DIVERGED: {len(bad)} of {n} runs of {filt} + {res} (runs "
                    f"{', '.join(map(str, bad))}); their metrics are not shown.**"]  # fmt: skip
    for filt in config.filters:
        out += [
            "",
            f"## Headline — {filt}",
            "",
            "Median [25%, 75%] over the filter seeds (the data are fixed); dead reckoning is",
            "deterministic. Differences are paired over seeds (bootstrap 95% CI of the mean",
            "difference, relative change of the means, Wilcoxon signed-rank p). The χ²(3) 95%",
            f"bound of the pose NEES is {CHI2_3_95:.2f}.",
            "",
            *headline_table(rr, filt),
        ]
        if filt in rr.grr_diagnostics:
            d = rr.grr_diagnostics[filt]
            out += [
                "",
                f"### Why GRR selects (or not) — {filt}, run {config.frame_run}",
                "",
                "| measure | value |",
                "|---|---|",
                *[f"| {label} | {_diag_value(k, d[k])} |" for k, label in _DIAG_LABELS],
            ]
    harness = summary_markdown(config, rr.rows, analysis, ())
    body = harness.split("\n## ", 1)[1] if "\n## " in harness else ""
    out += [
        "",
        "The sections below are the comparison harness's tables for these runs (diverged runs",
        "included there, as the harness counts them). The *(paper)* columns are the paper's",
        "simulation (Table III), not this data set.",
        "",
        "## " + body.rstrip("\n"),
        "",
        "## Dead reckoning",
        "",
        "The controls integrated from the true start pose (no sightings); covariance from the",
        "filters' control noise; map: mean of the sightings projected from that pose.",
    ]
    if rr.figures:
        out += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in rr.figures]
    return "\n".join(out) + "\n"


def robot_csv_rows(rr: RobotReplay) -> list[Row]:
    """The replay's own ``summary.csv`` rows: diverged runs, gate rejections, ratio to DR."""
    out: list[Row] = []
    for (filt, res), recs in rr.result.records.items():
        n = len(recs)
        bad = len(rr.diverged.get((filt, res), []))
        out.append(Row("diverged_runs", filt, res, "count", float(bad), float("nan"), n))
        ratio = run_values(rr, filt, res, "pose_rms_ratio_dr")
        gate = run_values(rr, filt, res, "gate_rejected")
        for name, v in (("pose_rms_ratio_dr", ratio), ("gate_rejected_fraction", gate)):
            med = _q(v)
            out.append(Row(name, filt, res, "median", med[0], float("nan"), med[3]))
    return out


def combined_rows(replays: Sequence[RobotReplay], n_boot: int = 10_000) -> list[dict[str, Any]]:
    """One row per (robot, filter, metric) of the headline metrics, plus pooled ``all`` rows
    (paired over every robot × seed)."""
    out: list[dict[str, Any]] = []
    if not replays:
        return out
    cfg0 = replays[0].config
    base = cfg0.baseline
    others = [r for r in cfg0.resamplers if r != base]
    pooled: dict[tuple[str, str, str], list[FloatArray]] = {}
    for rr in replays:
        for filt in rr.config.filters:
            for name, _, unit in HEADLINE:
                row: dict[str, Any] = {"robot": rr.config.robot, "filter": filt, "metric": name}
                for res in rr.config.resamplers:
                    v = run_values(rr, filt, res, name)
                    pooled.setdefault((filt, name, res), []).append(v)
                    med, lo, hi, n = _q(v)
                    row.update({f"{res}_median": med, f"{res}_q25": lo, f"{res}_q75": hi})
                    row[f"{res}_n"] = n
                    row[f"{res}_sum"] = float(np.nansum(v))
                row["dead_reckoning"] = _dr_value(rr, name)
                for o in others:
                    pr = _find(rr.rows, name, filt, f"{o}-{base}")
                    row.update(_paired_fields(o, base, pr))
                row["unit"] = unit
                out.append(row)
    for filt in cfg0.filters:
        for name, _, unit in HEADLINE:
            row = {"robot": "all", "filter": filt, "metric": name}
            for res in cfg0.resamplers:
                v = np.concatenate(pooled.get((filt, name, res), [np.zeros(0)]))
                med, lo, hi, n = _q(v)
                row.update({f"{res}_median": med, f"{res}_q25": lo, f"{res}_q75": hi})
                row[f"{res}_n"] = n
                row[f"{res}_sum"] = float(np.nansum(v))
            dr = [_dr_value(rr, name) for rr in replays]
            row["dead_reckoning"] = float(np.median(dr)) if dr else float("nan")
            for o in others:
                x = np.concatenate(pooled.get((filt, name, o), [np.zeros(0)]))
                y = np.concatenate(pooled.get((filt, name, base), [np.zeros(0)]))
                res_p = paired_mean_difference(x, y, seed=0, n_boot=n_boot)
                row.update(
                    {
                        f"{o}-{base}_diff": res_p.diff,
                        f"{o}-{base}_ci_low": res_p.diff_low,
                        f"{o}-{base}_ci_high": res_p.diff_high,
                        f"{o}-{base}_rel_change": res_p.rel,
                        f"{o}-{base}_p": res_p.p,
                        f"{o}-{base}_pairs": res_p.n,
                    }
                )
            row["unit"] = unit
            out.append(row)
    return out


def _find(rows: Sequence[Row], metric: str, filt: str, resampler: str) -> Row | None:
    for r in rows:
        if (r.metric, r.filter, r.resampler, r.kind) == (
            metric, filt, resampler, "paired_difference",
        ):  # fmt: skip
            return r
    return None


def _paired_fields(other: str, base: str, row: Row | None) -> dict[str, Any]:
    nan = float("nan")
    k = f"{other}-{base}"
    if row is None:
        return {f"{k}_{s}": nan for s in ("diff", "ci_low", "ci_high", "rel_change", "p")} | {
            f"{k}_pairs": 0
        }
    return {
        f"{k}_diff": row.mean,
        f"{k}_ci_low": row.ci_low,
        f"{k}_ci_high": row.ci_high,
        f"{k}_rel_change": row.rel_change,
        f"{k}_p": row.p_value,
        f"{k}_pairs": row.n,
    }


def _csv_value(v: Any) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else format(v, ".10g")
    return str(v)


def combined_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The text of the combined ``summary.csv`` (one row per robot, filter and metric)."""
    if not rows:
        return ""
    cols: list[str] = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_value(r.get(c, "")) for c in cols])
    return buf.getvalue()


def combined_markdown(
    replays: Sequence[RobotReplay], rows: Sequence[dict[str, Any]], command: str = ""
) -> str:
    """The text of the combined ``summary.md`` over robots."""
    if not replays:
        return ""
    cfg0 = replays[0].config
    base = cfg0.baseline
    order = [base] + [r for r in cfg0.resamplers if r != base]
    others = order[1:]
    out = [
        f"# Replay: {Path(cfg0.dataset).name}, robots "
        f"{', '.join(str(r.config.robot) for r in replays)}",
        "",
        f"{cfg0.particles} particles, {resampling_text(cfg0.resample_threshold)}, "
        f"{cfg0.runs} filter seeds per robot (study seed "
        f"{cfg0.seed}), downsample {cfg0.downsample}, sightings "
        f"{_assignment_text(cfg0.assign)}, noise `{cfg0.noise}`"
        + (" (oracle: fitted to ground truth)" if cfg0.noise != "self" else " (from the log alone)")
        + (f", χ² gate {cfg0.gate}" if cfg0.gate is not None else "")
        + (f", window [{cfg0.t_start}, {cfg0.t_end}] s" if cfg0.t_start or cfg0.t_end else "")
        + ". Cells: median [25%, 75%] over seeds; *all*: over every robot × seed, paired"
        " difference over all those pairs; dead reckoning *all*: median over robots.",
    ]
    if command:
        out += ["", f"Command: `{command}`"]
    for filt in cfg0.filters:
        for name, label, unit in HEADLINE:
            head = ["robot"] + [r.upper() for r in order] + ["dead reckoning"]
            head += [f"{o.upper()}−{base.upper()} [95% CI], change, p" for o in others]
            out += [
                "",
                f"## {label}" + (f" [{unit}]" if unit else "") + f" — {filt}",
                "",
                "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head),
            ]
            for r in rows:
                if r["filter"] != filt or r["metric"] != name:
                    continue
                cells = [str(r["robot"])]
                for res in order:
                    med, lo, hi = r[f"{res}_median"], r[f"{res}_q25"], r[f"{res}_q75"]
                    if name == "diverged":
                        cells.append(f"{r[f'{res}_sum']:.0f} of {r[f'{res}_n']}")
                        continue
                    cells.append(
                        "–" if not math.isfinite(med) else f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]"
                    )
                cells.append(_fmt(float(r["dead_reckoning"])))
                for o in others:
                    k = f"{o}-{base}"
                    d = r[f"{k}_diff"]
                    if not math.isfinite(d):
                        cells.append("–")
                        continue
                    p = r[f"{k}_p"]
                    cells.append(
                        f"{_fmt(d)} [{_fmt(r[f'{k}_ci_low'])}, {_fmt(r[f'{k}_ci_high'])}], "
                        f"{r[f'{k}_rel_change'] * 100:+.1f}%, "
                        f"p={'–' if not math.isfinite(p) else f'{p:.2g}'}"
                    )
                out.append("| " + " | ".join(cells) + " |")
    for filt in cfg0.filters:
        diag = [(rr.config.robot, rr.grr_diagnostics[filt]) for rr in replays
                if filt in rr.grr_diagnostics]  # fmt: skip
        if not diag:
            continue
        out += [
            "",
            f"## Why GRR selects (or not) — {filt}, run {cfg0.frame_run} of each robot",
            "",
            "| measure | " + " | ".join(f"robot {r}" for r, _ in diag) + " |",
            "|---|" + "---|" * len(diag),
        ]
        for key, label in _DIAG_LABELS:
            out.append(
                f"| {label} | " + " | ".join(_diag_value(key, d[key]) for _, d in diag) + " |"
            )
    out += ["", "## Per robot", ""]
    out += [f"- robot {rr.config.robot}: [{_rel(rr)}]({_rel(rr)})" for rr in replays]
    out += ["", *robot_tables(replays)]
    return "\n".join(out) + "\n"


#: Columns of :func:`robot_tables`: (metric, header).
_ROBOT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("rms_pose_error", "pose RMS [m]"),
    ("pose_rms_ratio_dr", "÷ dead reckoning"),
    ("final_feature_error", "landmark RMS, end [m]"),
    ("median_nees", "median NEES"),
    ("gate_rejected", "gate rejections"),
)


def robot_tables(replays: Sequence[RobotReplay]) -> list[str]:
    """Markdown: one table per robot — per filter + resampler (and dead reckoning) the median
    [25 %, 75 %] over seeds of pose RMS, its ratio to dead reckoning, the end-of-run landmark
    RMS, the median NEES and the gate's rejected fraction; diverged runs counted apart — and
    the log's counts (sightings kept, of robots, of unknown barcodes, rejected rows, gaps)."""
    out: list[str] = []
    for rr in replays:
        m = rr.trace.meta
        out += [
            f"### {rr.config.label}",
            "",
            f"{m.get('sightings_kept')} sightings; dropped: {m.get('sightings_robot', 0)} of "
            f"robots, {m.get('sightings_unknown_barcode', m.get('sightings_unknown_id', 0))} "
            f"unknown ids; {m.get('rejected_total', 0)} impossible rows; "
            f"{m.get('timing_gaps', 0)} timing gaps (longest {m.get('longest_gap', 0):.2f} s). "
            f"{noise_line(rr.config, rr.trace)}",
            "",
            "| | " + " | ".join(h for _, h in _ROBOT_COLUMNS) + " | diverged |",
            "|---|" + "---|" * (len(_ROBOT_COLUMNS) + 1),
        ]
        for filt in rr.config.filters:
            for res in rr.config.resamplers:
                cells = [_median_cell(run_values(rr, filt, res, k)) for k, _ in _ROBOT_COLUMNS]
                bad = run_values(rr, filt, res, "diverged")
                out.append(f"| {filt} + {res.upper()} | " + " | ".join(cells)
                           + f" | {int(bad.sum())} of {bad.size} |")  # fmt: skip
        dr = [_fmt(_dr_value(rr, k)) if k != "gate_rejected" else "–" for k, _ in _ROBOT_COLUMNS]
        out += ["| dead reckoning | " + " | ".join(dr) + " | – |", ""]
    return out


def _rel(rr: RobotReplay) -> str:
    return f"robot{rr.config.robot}/summary.md"


# --------------------------------------------------------------------------- figures, TUM


def _ellipse(mean: FloatArray, cov: FloatArray, k2: float, n: int = 48) -> FloatArray:
    """``(n, 2)`` points of the ellipse ``(x - m)^T C^-1 (x - m) = k2``."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.clip(vals, 0.0, None)
    a = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    pts: FloatArray = mean + (circle * np.sqrt(k2 * vals)) @ vecs.T
    return pts


def path_figures(
    config: ReplayConfig, trace: Trace, result: StudyResult, dr: Record, out_dir: Path
) -> list[str]:
    """``path_<resampler>.png`` (``path_<resampler>_<filter>`` with several filters): the frame
    run's estimated path against Vicon and dead reckoning, the final landmark estimates with
    their 95 % covariance ellipses, and the landmark ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grr_env.study.plots import COLORS

    names: list[str] = []
    truth = np.asarray(trace.true_poses, dtype=np.float64)
    lm_true = trace.landmarks
    multi = len(config.filters) > 1
    for filt in config.filters:
        for res in config.resamplers:
            rec = result.records[(filt, res)][config.frame_run]
            est = np.asarray(rec["pose_mean"])
            fig, ax = plt.subplots(figsize=(7, 7))
            ax.plot(truth[:, 0], truth[:, 1], color="k", lw=1.0, label="Vicon (true)")
            drp = np.asarray(dr["pose_mean"])
            ax.plot(drp[:, 0], drp[:, 1], color="0.6", lw=0.8, ls="--", label="dead reckoning")
            color = COLORS.get(res, "tab:blue")
            rms = metrics.run_rms(np.asarray(rec["pose_error"]))
            label = f"{res.upper()} estimate (run {config.frame_run}, RMS {rms:.2f} m)"
            ax.plot(est[:, 0], est[:, 1], color=color, lw=1.0, label=label)
            if lm_true is not None:
                ok = np.isfinite(lm_true[:, 0])
                ax.scatter(lm_true[ok, 0], lm_true[ok, 1], marker="s", s=40, facecolors="none",
                           edgecolors="k", label="landmarks (true)", zorder=4)  # fmt: skip
            if "final_landmark_means" in rec:
                mu = np.asarray(rec["final_landmark_means"])
                cov = np.asarray(rec["final_landmark_covs"])
                seen = np.asarray(rec["final_seen"], dtype=bool) & np.isfinite(mu[:, 0])
                semi = [
                    float(np.sqrt(_CHI2_2_95 * max(np.linalg.eigvalsh(cov[j])[-1], 0.0)))
                    for j in np.flatnonzero(seen)
                ]
                size = f", median major semi-axis {np.median(semi) * 100:.1f} cm" if semi else ""
                ax.scatter(mu[seen, 0], mu[seen, 1], marker="+", s=60, color=color,
                           label=f"landmarks (estimate), 95% ellipses{size}",
                           zorder=5)  # fmt: skip
                for j in np.flatnonzero(seen):
                    e = _ellipse(mu[j], cov[j], _CHI2_2_95)
                    ax.plot(e[:, 0], e[:, 1], color=color, lw=0.8)
                    if lm_true is not None and np.isfinite(lm_true[j, 0]):
                        ax.plot([mu[j, 0], lm_true[j, 0]], [mu[j, 1], lm_true[j, 1]],
                                color=color, lw=0.5, ls=":")  # fmt: skip
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title(
                f"{trace.meta.get('dataset', '')} robot {config.robot}: {filt} + "
                f"{res.upper()}, {config.particles} particles",
                fontsize=10,
            )
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
            fig.tight_layout()
            name = f"path_{res}" + (f"_{filt}" if multi else "") + ".png"
            out_dir.mkdir(parents=True, exist_ok=True)
            fig.savefig(out_dir / name, dpi=110)
            plt.close(fig)
            names.append(name)
    return names


def export_tum(trace: Trace, result: StudyResult, dr: Record, out_dir: Path) -> list[str]:
    """TUM files of the true, dead-reckoned and every run's estimated trajectory, all at the
    step end times (``trace_timestamps(trace)[1:]``), so evo's APE on a pair equals the run's
    RMS pose error. Returns the file names written."""
    from grr_env.tum import trace_timestamps, write_tum

    out_dir.mkdir(parents=True, exist_ok=True)
    truth = np.asarray(trace.true_poses, dtype=np.float64)[1:]
    stamps = trace_timestamps(trace)[1:]
    names = []
    t_dr = np.asarray(dr["pose_mean"]).shape[0]
    write_tum(out_dir / "true.tum", stamps[:t_dr], truth[:t_dr])
    write_tum(out_dir / "dead_reckoning.tum", stamps[:t_dr], np.asarray(dr["pose_mean"]))
    names += ["true.tum", "dead_reckoning.tum"]
    for (filt, res), recs in result.records.items():
        for i, rec in enumerate(recs):
            est = np.asarray(rec["pose_mean"])
            ok = np.isfinite(est).all(axis=1)  # a diverged run stops early
            name = f"{filt}_{res}_r{i:04d}.tum"
            write_tum(out_dir / name, stamps[: est.shape[0]][ok], est[ok])
            names.append(name)
    return names
