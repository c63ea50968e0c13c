"""From run records to per-run metrics, Table III's rows and the paired comparisons.

Per-run metrics (:data:`RUN_METRICS`) are functions of one record (see
:mod:`grr_env.study.runner` for its keys and :mod:`grr_env.metrics` for the definitions); spread
metrics (:data:`SPREAD_METRICS`) are the sample std over runs of a per-run metric — Table III's
"error std" rows. Studies with unknown data association add :data:`ASSOCIATION`
(:func:`metrics_for`). Analysis settings (:class:`Analysis`: the ancestry look-back, the failure
detector, the bootstrap) are applied when summarising, so changing them never needs a re-run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats as sps

from grr_env import metrics
from grr_env.study.config import StudyConfig, stable_hash
from grr_env.study.stats import PairedResult, paired_mean_difference, paired_spread_difference
from grr_env.study.store import Record

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Analysis:
    """Settings of the summary (not of the runs).

    Attributes:
        ancestry_k: look-back ``k`` [steps] of the unique-ancestor count.
        failure_factor: sudden-failure jump factor (:func:`grr_env.metrics.failure_onsets`).
        failure_window_s: its trailing window [s] (converted with the trace's dt).
        failure_min_error: its error floor [m].
        n_boot: bootstrap resamples / permutation draws.
        confidence: confidence level of the intervals.
    """

    ancestry_k: int = 10
    failure_factor: float = metrics.FAILURE_FACTOR
    failure_window_s: float = metrics.FAILURE_WINDOW_S
    failure_min_error: float = metrics.FAILURE_MIN_ERROR
    n_boot: int = 10_000
    confidence: float = 0.95

    def __post_init__(self) -> None:
        if self.ancestry_k < 1:
            raise ValueError(f"ancestry_k must be >= 1, got {self.ancestry_k}")
        # NaN or inf here would silently switch the failure detector off (no error exceeds it)
        if not (math.isfinite(self.failure_factor) and self.failure_factor > 1):
            raise ValueError(
                f"failure_factor must be a finite number > 1, got {self.failure_factor}"
            )
        if not (math.isfinite(self.failure_window_s) and self.failure_window_s > 0):
            raise ValueError(
                f"failure_window_s must be a finite number > 0, got {self.failure_window_s}"
            )
        if not (math.isfinite(self.failure_min_error) and self.failure_min_error >= 0):
            raise ValueError(
                f"failure_min_error must be a finite number >= 0, got {self.failure_min_error}"
            )
        if self.n_boot < 100:
            raise ValueError(f"n_boot must be >= 100, got {self.n_boot}")
        if not 0 < self.confidence < 1:
            raise ValueError(f"confidence must be in (0, 1), got {self.confidence}")


@dataclass(frozen=True)
class MetricSpec:
    """One reported metric.

    Attributes:
        name: machine name (the ``metric`` column of ``summary.csv``).
        label: human label (``summary.md``).
        unit: unit shown in the tables.
        fn: per-run value from a record (``None`` for spread metrics).
        paper: the paper's Table III values ``{"grr": .., "rsr": ..}`` where it gives them.
        paper_change: the paper's stated change (its "Remarks" column), a fraction.
        deterministic: False for wall-clock measurements.
        scale: display factor (e.g. 1000 for ms).
        of: for a spread metric, the per-run metric whose std over runs it is.
    """

    name: str
    label: str
    unit: str
    fn: Callable[[Record, Analysis], float] | None
    paper: dict[str, float] | None = None
    deterministic: bool = True
    of: str | None = None
    paper_change: float | None = None


def _f(x: Any) -> float:
    return float(np.asarray(x))


def _nanmean(x: Any) -> float:
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")


def _rms_pose(r: Record, a: Analysis) -> float:
    return metrics.run_rms(r["pose_error"])


def _rms_feature(r: Record, a: Analysis) -> float:
    return metrics.run_rms(r["feature_rms"])


def _final_feature(r: Record, a: Analysis) -> float:
    return metrics.finite_rms(r["final_feature_errors"])


def _rms_heading(r: Record, a: Analysis) -> float:
    return math.degrees(metrics.run_rms(r["heading_error"]))


def _run_time(r: Record, a: Analysis) -> float:
    return _f(r["run_time"])


def _step_time(r: Record, a: Analysis) -> float:
    st = np.asarray(r["step_time"], dtype=np.float64)
    st = st[np.isfinite(st)]
    return float(np.median(st)) * 1e3 if st.size else float("nan")


def _median_nees(r: Record, a: Analysis) -> float:
    """Median over steps (the NEES of a collapsing particle cloud is heavy-tailed: a mean over
    steps is dominated by a few near-singular covariances)."""
    e = np.asarray(r["nees"], dtype=np.float64)
    e = e[np.isfinite(e)]
    return float(np.median(e)) if e.size else float("nan")


def _nees_optimistic(r: Record, a: Analysis) -> float:
    e = np.asarray(r["nees"], dtype=np.float64)
    e = e[np.isfinite(e)]
    if not e.size:
        return float("nan")
    bound = float(sps.chi2.ppf(a.confidence + (1 - a.confidence) / 2, 3))
    return float(np.mean(e > bound))


def _mean_ess(r: Record, a: Analysis) -> float:
    return _nanmean(r["ess"])


def _mean_distinct(r: Record, a: Analysis) -> float:
    res = np.asarray(r["resampled"], dtype=bool)
    return _nanmean(np.asarray(r["distinct"], dtype=np.float64)[res]) if res.any() else float("nan")


def _steps(r: Record) -> int:
    """Steps the filter completed (all, unless it diverged)."""
    d = int(np.asarray(r["diverged_at"]))
    return d if d >= 0 else int(np.asarray(r["pose_error"]).shape[0])


def _unique_anc(r: Record, a: Analysis) -> float:
    anc = np.asarray(r["ancestors"])[: _steps(r)]
    if not anc.size:
        return float("nan")
    return float(np.mean(metrics.unique_ancestors(anc, a.ancestry_k)))


def _roots(r: Record, a: Analysis) -> float:
    anc = np.asarray(r["ancestors"])[: _steps(r)]
    if not anc.size:
        return float("nan")
    return float(metrics.lineage_roots(anc)[-1])


def _eep_mean(r: Record, a: Analysis) -> float:
    return _nanmean(r["eep"])


def _eep_var(r: Record, a: Analysis) -> float:
    e = np.asarray(r["eep"], dtype=np.float64)
    e = e[np.isfinite(e)]
    return float(np.var(e)) if e.size else float("nan")


def _grr_selected(r: Record, a: Analysis) -> float:
    return _nanmean(r["grr_selected"])


def _grr_dist_sel(r: Record, a: Analysis) -> float:
    return _nanmean(r["grr_dist_selected"])


def _grr_dist_all(r: Record, a: Analysis) -> float:
    """Mean distance of all particles over the steps where GRR selected some (paired steps)."""
    sel = np.asarray(r["grr_selected"], dtype=np.float64)
    mask = np.isfinite(sel) & (sel > 0)
    return _nanmean(np.asarray(r["dist_all"])[mask]) if mask.any() else float("nan")


def _dist_all(r: Record, a: Analysis) -> float:
    return _nanmean(r["dist_all"])


def _failures(r: Record, a: Analysis) -> float:
    e = np.asarray(r["pose_error"], dtype=np.float64)
    times = np.asarray(r["times"], dtype=np.float64)
    dt = np.diff(np.concatenate([[0.0], times])) if times.size else np.ones(1)
    w = metrics.window_steps(a.failure_window_s, dt)
    return float(metrics.count_failures(e, w, a.failure_factor, a.failure_min_error))


def _diverged(r: Record, a: Analysis) -> float:
    return float(int(np.asarray(r["diverged_at"])) >= 0)


def _rec(key: str) -> Callable[[Record, Analysis], float]:
    """A per-run value stored in the record as ``key`` (NaN if absent)."""

    def fn(r: Record, a: Analysis) -> float:
        return _f(r[key]) if key in r else float("nan")

    return fn


def _final(key: str) -> Callable[[Record, Analysis], float]:
    """The last step's value of the per-step array ``key`` (NaN if absent or empty)."""

    def fn(r: Record, a: Analysis) -> float:
        x = np.asarray(r[key], dtype=np.float64) if key in r else np.zeros(0)
        return float(x[-1]) if x.size else float("nan")

    return fn


def _mean_of(key: str) -> Callable[[Record, Analysis], float]:
    """Mean over steps of the per-step array ``key`` (NaN if absent)."""

    def fn(r: Record, a: Analysis) -> float:
        return _nanmean(r[key]) if key in r else float("nan")

    return fn


#: Table III's rows, in the paper's order (per-run metrics and spreads).
TABLE_III: tuple[MetricSpec, ...] = (
    MetricSpec(
        "rms_pose_error",
        "RMS pose error",
        "m",
        _rms_pose,
        {"grr": 0.2326, "rsr": 0.3454},
        paper_change=-0.327,
    ),
    MetricSpec(
        "pose_error_std",
        "pose error std",
        "m",
        None,
        {"grr": 0.1010, "rsr": 0.1658},
        of="rms_pose_error",
        paper_change=-0.391,
    ),
    MetricSpec(
        "rms_feature_error",
        "RMS feature error",
        "m",
        _rms_feature,
        {"grr": 0.2175, "rsr": 0.3361},
        paper_change=-0.353,
    ),
    MetricSpec(
        "feature_error_std",
        "feature error std",
        "m",
        None,
        {"grr": 0.0927, "rsr": 0.1998},
        of="rms_feature_error",
        paper_change=-0.535,
    ),
    MetricSpec(
        "run_time",
        "run time",
        "s",
        _run_time,
        {"grr": 174.49, "rsr": 167.51},
        deterministic=False,
        paper_change=0.042,
    ),
)

#: Measures beyond the paper (per-run metrics).
BEYOND: tuple[MetricSpec, ...] = (
    MetricSpec("final_feature_error", "RMS feature error at the end", "m", _final_feature),
    MetricSpec("rms_heading_error", "RMS heading error", "deg", _rms_heading),
    MetricSpec("step_time", "median step time", "ms", _step_time, deterministic=False),
    MetricSpec("median_nees", "median over steps of the pose NEES (3 DOF)", "", _median_nees),
    MetricSpec(
        "nees_optimistic_fraction", "steps with NEES above the χ²(3) bound", "", _nees_optimistic
    ),
    MetricSpec("mean_ess", "mean ESS before resampling", "particles", _mean_ess),
    MetricSpec("mean_distinct", "mean distinct particles after resampling", "", _mean_distinct),
    MetricSpec("mean_unique_ancestors", "mean unique ancestors k steps back", "", _unique_anc),
    MetricSpec("final_lineage_roots", "initial particles still ancestral at the end", "", _roots),
    MetricSpec("eep_mean", "EEP (eq. 3), mean over steps", "m", _eep_mean),
    MetricSpec("eep_var", "EEP (eq. 3), variance over steps", "m²", _eep_var),
    MetricSpec("mean_particle_distance", "mean particle distance to truth", "m", _dist_all),
    MetricSpec("grr_dist_selected", "distance to truth, GRR-selected", "m", _grr_dist_sel),
    MetricSpec("grr_dist_all", "distance to truth, all (same steps)", "m", _grr_dist_all),
    MetricSpec("failures", "sudden estimation failures per run", "", _failures),
    MetricSpec("diverged", "runs where the filter diverged", "", _diverged),
)

#: GRR's mechanism (:mod:`grr_env.study.diagnostics`), every resampler's runs; the paper
#: reports the first two for its RSR runs and the selected count for GRR.
MECHANISM: tuple[MetricSpec, ...] = (
    MetricSpec(
        "rejection_ratio", "share of particles with no copy, per resampling", "",
        _mean_of("rejection_ratio"), {"rsr": 0.2394},
    ),
    MetricSpec(
        "weight_cv", "weight std / mean at resampling", "", _mean_of("weight_cv"),
        {"rsr": 0.2841},
    ),
    MetricSpec(
        "groups_all_above_mean", "KD groups with every member above the mean weight", "",
        _mean_of("groups_all_above_mean"),
    ),
    MetricSpec(
        "groups_even", "KD groups with even weights ((max − min)/max < evenness)", "",
        _mean_of("groups_even"),
    ),
    MetricSpec(
        "groups_qualifying", "KD groups passing every GRR condition", "",
        _mean_of("groups_qualifying"),
    ),
    MetricSpec(
        "weight_position_corr", "Spearman corr. of weight and distance to the true pose", "",
        _mean_of("weight_position_corr"),
    ),
    MetricSpec(
        "grr_selected", "GRR-selected particles per step", "", _grr_selected, {"grr": 6.2}
    ),
)  # fmt: skip

#: Unknown data association (``association="ml"`` studies; :mod:`grr_env.metrics`).
ASSOCIATION: tuple[MetricSpec, ...] = (
    MetricSpec(
        "association_accuracy",
        "association accuracy, (particle, observation) pairs",
        "",
        _rec("assoc_accuracy_total"),
    ),
    MetricSpec(
        "association_weighted_accuracy",
        "association accuracy, particles weighted",
        "",
        _rec("assoc_weighted_accuracy"),
    ),
    MetricSpec(
        "clutter_association_rate",
        "false detections fused with a true landmark",
        "",
        _rec("clutter_association_rate"),
    ),
    MetricSpec("final_map_size", "landmarks in the map at the end", "", _final("map_size")),
    MetricSpec("final_map_spurious", "spurious landmarks at the end", "", _final("map_spurious")),
    MetricSpec("final_map_missed", "missed landmarks at the end", "", _final("map_missed")),
    MetricSpec(
        "mean_map_spurious", "spurious landmarks, mean over steps", "", _mean_of("map_spurious")
    ),
)

ALL_METRICS: tuple[MetricSpec, ...] = TABLE_III + MECHANISM + BEYOND
RUN_METRICS: tuple[MetricSpec, ...] = tuple(m for m in ALL_METRICS if m.fn is not None)
SPREAD_METRICS: tuple[MetricSpec, ...] = tuple(m for m in ALL_METRICS if m.fn is None)
METRICS_BY_NAME: dict[str, MetricSpec] = {m.name: m for m in ALL_METRICS + ASSOCIATION}


def metrics_for(config: Any) -> tuple[MetricSpec, ...]:
    """The metrics reported for ``config``: :data:`ALL_METRICS`, plus :data:`ASSOCIATION` when
    its ``association`` is ``"ml"``."""
    ml = getattr(config, "association", "known") == "ml"
    return ALL_METRICS + ASSOCIATION if ml else ALL_METRICS


def per_run_values(
    records: Sequence[Record],
    analysis: Analysis,
    specs: Sequence[MetricSpec] = RUN_METRICS,
) -> dict[str, FloatArray]:
    """``metric name -> (R,)`` per-run values of every per-run metric (of ``specs``)."""
    out: dict[str, FloatArray] = {}
    for spec in specs:
        if spec.fn is None:
            continue
        assert spec.fn is not None
        out[spec.name] = np.array([spec.fn(r, analysis) for r in records], dtype=np.float64)
    return out


def stack(records: Sequence[Record], key: str) -> FloatArray:
    """``(R, T)`` per-step array ``key`` over runs (shorter runs padded with NaN)."""
    rows = [np.asarray(r[key], dtype=np.float64) for r in records]
    t = max((row.shape[0] for row in rows), default=0)
    out = np.full((len(rows), t), np.nan)
    for i, row in enumerate(rows):
        out[i, : row.shape[0]] = row
    return out


def time_axis(records: Sequence[Record]) -> FloatArray:
    """Elapsed times [s] of the longest run (the x axis of the over-time figures)."""
    longest = max(records, key=lambda r: np.asarray(r["times"]).shape[0])
    return np.asarray(longest["times"], dtype=np.float64)


@dataclass(frozen=True)
class Row:
    """One tidy row of ``summary.csv``."""

    metric: str
    filter: str
    resampler: str
    kind: str  # "value" or "paired_difference"
    mean: float
    std: float
    n: int
    ci_low: float = float("nan")
    ci_high: float = float("nan")
    rel_change: float = float("nan")
    rel_ci_low: float = float("nan")
    rel_ci_high: float = float("nan")
    p_value: float = float("nan")
    test: str = ""
    paper: float = float("nan")
    unit: str = ""
    deterministic: bool = True


def _paper_rel(spec: MetricSpec, treat: str, base: str) -> float:
    if spec.paper_change is not None and (treat, base) == ("grr", "rsr"):
        return spec.paper_change
    if spec.paper and treat in spec.paper and base in spec.paper:
        return spec.paper[treat] / spec.paper[base] - 1.0
    return float("nan")


def summarize(
    config: StudyConfig,
    records: dict[tuple[str, str], list[Record]],
    analysis: Analysis | None = None,
) -> list[Row]:
    """Every row of the summary: values per (metric, filter, resampler), then paired differences
    of each other resampler against the baseline, and the across-run aggregates."""
    a = analysis or Analysis()
    rows: list[Row] = []
    base = config.baseline
    specs = metrics_for(config)
    for filt in config.filters:
        values = {r: per_run_values(records[(filt, r)], a, specs) for r in config.resamplers}
        for spec in specs:
            for res in config.resamplers:
                v = values[res][spec.of or spec.name]
                fin = v[np.isfinite(v)]
                paper = (spec.paper or {}).get(res, float("nan"))
                if spec.fn is None:
                    mean = float(np.std(fin, ddof=1)) if fin.size > 1 else float("nan")
                    std = float("nan")
                else:
                    mean = float(fin.mean()) if fin.size else float("nan")
                    std = float(np.std(fin, ddof=1)) if fin.size > 1 else float("nan")
                rows.append(
                    Row(
                        spec.name, filt, res, "value", mean, std, int(fin.size),
                        paper=paper, unit=spec.unit, deterministic=spec.deterministic,
                    )
                )  # fmt: skip
            for res in config.resamplers:
                if res == base:
                    continue
                x = values[res][spec.of or spec.name]
                y = values[base][spec.of or spec.name]
                seed = int(stable_hash([config.seed, filt, res, spec.name], 8), 16)
                fn = paired_spread_difference if spec.fn is None else paired_mean_difference
                pr: PairedResult = fn(x, y, seed=seed, n_boot=a.n_boot, confidence=a.confidence)
                rows.append(
                    Row(
                        spec.name, filt, f"{res}-{base}", "paired_difference", pr.diff,
                        float("nan"), pr.n, pr.diff_low, pr.diff_high, pr.rel, pr.rel_low,
                        pr.rel_high, pr.p, pr.test, _paper_rel(spec, res, base), spec.unit,
                        spec.deterministic,
                    )
                )  # fmt: skip
        rows.extend(_aggregate_rows(filt, config, records, a))
    return rows


def _aggregate_rows(
    filt: str, config: StudyConfig, records: dict[tuple[str, str], list[Record]], a: Analysis
) -> list[Row]:
    """Across-run quantities with no per-run value (no paired test)."""
    rows: list[Row] = []
    for res in config.resamplers:
        recs = records[(filt, res)]
        pe = stack(recs, "pose_error")
        fe = stack(recs, "feature_rms")
        _, pe_sd = metrics.across_runs(pe)
        _, fe_sd = metrics.across_runs(fe)
        avg, counts = metrics.average_nees(stack(recs, "nees"))
        m = int(counts.max()) if counts.size else 0
        inband = metrics.fraction_in_band(avg, metrics.nees_band(m)) if m else float("nan")
        rms = np.array([_rms_pose(r, a) for r in recs])
        fails = np.array([_failures(r, a) for r in recs])
        failed_rms = rms[fails > 0]
        for name, val, n, unit in (
            ("pose_error_std_fig6", _nanmean(pe_sd), len(recs), "m"),
            ("feature_error_std_fig6", _nanmean(fe_sd), len(recs), "m"),
            ("nees_in_band_fraction", inband, m, ""),
            ("rms_pose_error_failed_runs", _nanmean(failed_rms), int(failed_rms.size), "m"),
            ("runs_with_failure", float(np.mean(fails > 0)), len(recs), ""),
        ):
            rows.append(Row(name, filt, res, "aggregate", float(val), float("nan"), n, unit=unit))
    return rows


#: Labels of the aggregate rows.
AGGREGATE_LABELS: dict[str, str] = {
    "pose_error_std_fig6": "pose error std over runs, time-averaged (Fig. 6 reading)",
    "feature_error_std_fig6": "feature error std over runs, time-averaged (Fig. 7 reading)",
    "nees_in_band_fraction": "steps with run-averaged NEES inside the χ² 95% band",
    "rms_pose_error_failed_runs": "RMS pose error of runs with a sudden failure",
    "runs_with_failure": "fraction of runs with at least one sudden failure",
}
