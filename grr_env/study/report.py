"""``summary.csv`` (tidy) and ``summary.md`` (Table III's layout, ours beside the paper's).

``summary.csv`` has one row per (metric, filter, resampler) with ``kind = value`` (``mean``,
``std`` over runs, ``n`` runs; for the spread metrics ``pose_error_std`` / ``feature_error_std``
``mean`` holds the std over runs), rows ``kind = paired_difference`` with ``resampler`` like
``grr-rsr`` (``mean`` = the difference, its bootstrap CI, the relative change and its CI, the
p-value and its test), and ``kind = aggregate`` rows for across-run quantities. Columns::

    metric,filter,resampler,kind,mean,std,n,ci_low,ci_high,rel_change,rel_ci_low,rel_ci_high,
    p_value,test,paper,unit,deterministic

Numbers are written with 10 significant digits, NaN as an empty field. ``deterministic`` is
``False`` for the wall-clock rows (run and step time), which differ between otherwise identical
studies.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path

from grr_env.study.aggregate import (
    AGGREGATE_LABELS,
    ASSOCIATION,
    BEYOND,
    MECHANISM,
    METRICS_BY_NAME,
    TABLE_III,
    Analysis,
    MetricSpec,
    Row,
)
from grr_env.study.config import StudyConfig
from grr_env.study.store import atomic_write_text

CSV_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(Row))


def _num(x: float) -> str:
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return str(x)
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    return format(float(x), ".10g")


def rows_to_csv(rows: Sequence[Row]) -> str:
    """The tidy CSV text of ``rows``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow(
            [
                _num(v) if isinstance(v, float | int) and not isinstance(v, bool) else str(v)
                for v in (getattr(r, c) for c in CSV_COLUMNS)
            ]
        )
    return buf.getvalue()


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    ax = abs(x)
    if ax != 0 and (ax < 1e-3 or ax >= 1e5):
        return f"{x:.3e}"
    return f"{x:.{digits}f}"


def _pct(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x * 100:+.1f}%"


def _p(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.2g}" if x >= 1e-3 else f"{x:.1e}"


def _label(spec: MetricSpec) -> str:
    unit = f" [{spec.unit}]" if spec.unit else ""
    mark = " †" if not spec.deterministic else ""
    return f"{spec.label}{unit}{mark}"


def _table(
    specs: Sequence[MetricSpec],
    rows: Sequence[Row],
    config: StudyConfig,
    filt: str,
    with_paper: bool,
    paper_column: bool = False,
) -> list[str]:
    """One markdown table; ``with_paper``: the paper's GRR and RSR columns and its change;
    ``paper_column``: one column with the paper's figure and the resampler it is for."""
    base = config.baseline
    order = [base] + [r for r in config.resamplers if r != base]
    others = order[1:]
    by = {(r.metric, r.resampler, r.kind): r for r in rows if r.filter == filt}
    head = ["metric"] + [f"{r.upper()} (ours)" for r in order]
    for o in others:
        head += [f"{o.upper()}−{base.upper()} [95% CI]", "change [95% CI]", "p"]
    paper_cols = [r for r in ("grr", "rsr") if with_paper]
    head += [f"{r.upper()} (paper)" for r in paper_cols]
    if with_paper:
        head.append("change (paper)")
    if paper_column:
        head.append("paper")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for spec in specs:
        cells = [_label(spec)]
        for res in order:
            v = by.get((spec.name, res, "value"))
            if v is None:
                cells.append("–")
            elif spec.fn is None or not math.isfinite(v.std):
                cells.append(_fmt(v.mean))
            else:
                cells.append(f"{_fmt(v.mean)} ± {_fmt(v.std)}")
        for o in others:
            d = by.get((spec.name, f"{o}-{base}", "paired_difference"))
            if d is None:
                cells += ["–", "–", "–"]
                continue
            cells.append(f"{_fmt(d.mean)} [{_fmt(d.ci_low)}, {_fmt(d.ci_high)}]")
            cells.append(f"{_pct(d.rel_change)} [{_pct(d.rel_ci_low)}, {_pct(d.rel_ci_high)}]")
            cells.append(f"{_p(d.p_value)} ({d.test})")
        if with_paper:
            paper = spec.paper or {}
            cells += [_fmt(paper[r]) if r in paper else "–" for r in paper_cols]
            if spec.paper_change is not None:
                cells.append(_pct(spec.paper_change))
            else:
                cells.append("–")
        if paper_column:
            cells.append(
                ", ".join(f"{_fmt(v)} ({k.upper()})" for k, v in (spec.paper or {}).items()) or "–"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _aggregate_table(rows: Sequence[Row], config: StudyConfig, filt: str) -> list[str]:
    base = config.baseline
    order = [base] + [r for r in config.resamplers if r != base]
    by = {(r.metric, r.resampler): r for r in rows if r.filter == filt and r.kind == "aggregate"}
    head = ["measure"] + [f"{r.upper()} (ours)" for r in order]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, label in AGGREGATE_LABELS.items():
        cells = [label]
        for res in order:
            r = by.get((name, res))
            cells.append("–" if r is None else f"{_fmt(r.mean)} (n={r.n})")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def summary_markdown(
    config: StudyConfig, rows: Sequence[Row], analysis: Analysis, figures: Sequence[str] = ()
) -> str:
    """The text of ``summary.md``."""
    out = [
        "# RSR vs GRR comparison study",
        "",
        f"World `{config.world}`, route `{config.route}`, {config.particles} particles, "
        f"{config.runs} runs, seed {config.seed}, filters {', '.join(config.filters)}, "
        f"resamplers {', '.join(config.resamplers)} (baseline `{config.baseline}`), "
        f"configuration hash `{config.config_hash()}`"
        + (f", first {config.max_steps} steps" if config.max_steps else "")
        + ".",
    ]
    if config.resampler_params:
        out.append(f"Resampler parameters: `{dict(config.resampler_params)}`.")
    if config.sim:
        out.append(f"Simulation overrides: `{dict(config.sim)}`.")
    ml = config.association == "ml"
    if ml:
        out.append(
            "Unknown data association: the sensor reports no identities; every particle "
            "associates by maximum likelihood"
            + (f" (`{dict(config.association_params)}`)" if config.association_params else "")
            + ". The landmark estimate is the best particle's map, labelled against the truth "
            "(`grr_env.metrics`)."
        )
    for filt in config.filters:
        out += [
            "",
            f"## Table III — {filt}",
            "",
            "Ours: mean ± std over runs of the per-run value; the *std* rows are the std over",
            "runs of the per-run RMS (the paper's reading, see `grr_env.metrics`). Differences",
            "are paired over seeds (bootstrap 95% CI; Wilcoxon signed-rank p for means, sign-flip",
            "permutation p for stds).",
            "",
            *_table(TABLE_III, rows, config, filt, with_paper=True),
            "",
            "† wall clock: the filter's step time summed over the run (the paper's run time",
            "covers its whole simulation on a 3 GHz PC); not deterministic.",
            "",
            f"## GRR's mechanism — {filt}",
            "",
            "The paper's own diagnostics beside ours, for every resampler's runs: rejection and",
            "weight CV at each resampling, and the share of KD groups (GRR's grouping and",
            "parameters) passing each of GRR's conditions at each step (`grr_env.study.",
            "diagnostics`). A scheme giving each particle ⌊Nw⌋ or ⌈Nw⌉ copies (RSR) has",
            "weight CV ≥ 2 × rejection ratio on the same weights.",
            "",
            *_table(MECHANISM, rows, config, filt, with_paper=False, paper_column=True),
            "",
            f"## Beyond the paper — {filt}",
            "",
            *_table(BEYOND, rows, config, filt, with_paper=False),
            "",
        ]
        if ml:
            out += [
                f"## Unknown data association — {filt}",
                "",
                *_table(ASSOCIATION, rows, config, filt, with_paper=False),
                "",
            ]
        out += [
            *_aggregate_table(rows, config, filt),
        ]
    out += [
        "",
        "## Definitions",
        "",
        "- Pose estimate: the weighted particle mean; pose error: xy distance to the truth after",
        "  each step; per-run RMS = sqrt(mean over steps of e²).",
        "- Feature error: RMS over the landmarks seen so far of the weighted-mean landmark",
        "  estimate's distance to the truth; per-run value: RMS over steps.",
        "- NEES: 3-DOF pose NEES with the belief's pose covariance; bound/band from χ².",
        f"- Unique ancestors: k = {analysis.ancestry_k} steps back. EEP: paper eq. 3 with the",
        "  pre-resampling weights, distances and copy counts, over resampling steps.",
        f"- Sudden failure: error > {analysis.failure_factor:g}× its median over the previous "
        f"{analysis.failure_window_s:g} s and > {analysis.failure_min_error:g} m; consecutive",
        "  steps count once.",
    ]
    if figures:
        out += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in figures]
    return "\n".join(out) + "\n"


def write_summary(
    out_dir: str | Path,
    config: StudyConfig,
    rows: Sequence[Row],
    analysis: Analysis,
    figures: Sequence[str] = (),
) -> tuple[Path, Path]:
    """Write ``summary.csv`` and ``summary.md`` into ``out_dir`` (atomically)."""
    out = Path(out_dir)
    csv_path = out / "summary.csv"
    md_path = out / "summary.md"
    atomic_write_text(csv_path, rows_to_csv(rows))
    atomic_write_text(md_path, summary_markdown(config, rows, analysis, figures))
    return csv_path, md_path


def deterministic_csv(text: str) -> str:
    """``summary.csv`` text without its wall-clock rows (for comparing two studies)."""
    lines = text.splitlines()
    head = lines[0].split(",")
    col = head.index("deterministic")
    keep = [lines[0]] + [ln for ln in lines[1:] if next(csv.reader([ln]))[col] != "False"]
    return "\n".join(keep) + "\n"


__all__ = [
    "CSV_COLUMNS",
    "METRICS_BY_NAME",
    "deterministic_csv",
    "rows_to_csv",
    "summary_markdown",
    "write_summary",
]
