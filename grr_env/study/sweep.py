"""``--sweep``: GRR's parameters and the noise regime, each point a paired study against RSR.

Two one-factor grids around the base study (each point is its own configuration, so its runs are
stored under its own hash and resume like any study):

* **GRR parameters** — ``group_fraction`` × ``evenness`` (:data:`GROUP_FRACTIONS`,
  :data:`EVENNESS`) at the base noise. The baseline's runs do not depend on GRR's parameters and
  are shared by every point.
* **Noise regime** — motion noise × sensor noise (:data:`NOISE_REGIMES`): the simulation's
  control noise (``sigma_v`` and ``sigma_g`` / ``sigma_omega``) and observation noise
  (``sigma_r``, ``sigma_b``) scaled from the base :class:`~grr_env.simulate.SimConfig`, with the
  filter told the scaled covariances (the trace carries them). The grid includes the paper's
  motivating case, noisy motion with an accurate sensor (×3 motion, ×0.2 sensor).

Outputs in ``DIR``: ``sweep.csv`` (one row per point and metric: baseline and treatment means,
relative change with its bootstrap CI and the paired p-value), ``sweep.md``, and
``sweep.png`` / ``sweep_feature.png`` (heat maps of the change in RMS pose / feature error).
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grr_env.study.aggregate import Analysis, per_run_values
from grr_env.study.config import StudyConfig, stable_hash
from grr_env.study.outputs import claim, lock_out_dir, publish
from grr_env.study.plots import sweep_figure
from grr_env.study.runner import run_study
from grr_env.study.stats import paired_mean_difference, paired_spread_difference
from grr_env.study.store import atomic_write_text

#: GRR group fractions swept (for 50 particles: KD depth 3, 2 (the paper's), 1).
GROUP_FRACTIONS: tuple[float, ...] = (0.1, 0.2, 0.4)
#: GRR evenness thresholds swept (the paper's 0.3 in the middle).
EVENNESS: tuple[float, ...] = (0.1, 0.3, 0.5)
#: Motion-noise and sensor-noise scale factors of the noise grid.
MOTION_SCALES: tuple[float, ...] = (1.0, 3.0)
SENSOR_SCALES: tuple[float, ...] = (1.0, 0.2)

#: Metrics compared at every sweep point.
SWEEP_METRICS: tuple[str, ...] = (
    "rms_pose_error",
    "pose_error_std",
    "rms_feature_error",
    "feature_error_std",
    "failures",
    "median_nees",
)


@dataclass(frozen=True)
class NoiseRegime:
    """Motion and sensor noise scale factors relative to the base simulation."""

    motion: float
    sensor: float

    @property
    def label(self) -> str:
        """Short description, e.g. ``motion ×3, sensor ×0.2``."""
        return f"motion ×{self.motion:g}, sensor ×{self.sensor:g}"


NOISE_REGIMES: tuple[NoiseRegime, ...] = tuple(
    NoiseRegime(m, s) for m in MOTION_SCALES for s in SENSOR_SCALES
)


def noise_overrides(config: StudyConfig, motion: float, sensor: float) -> dict[str, Any]:
    """``config.sim`` with the control and observation noise std scaled by the factors."""
    if motion <= 0 or sensor <= 0:
        raise ValueError(f"noise scale factors must be > 0, got motion={motion}, sensor={sensor}")
    base = config.sim_config()
    sim = dict(config.sim)
    for name in ("sigma_v", "sigma_g", "sigma_omega"):
        sim[name] = float(getattr(base, name)) * motion
    for name in ("sigma_r", "sigma_b"):
        sim[name] = float(getattr(base, name)) * sensor
    return sim


def _point_rows(
    config: StudyConfig, out_dir: Path, analysis: Analysis, point: dict[str, Any], **run_kw: Any
) -> list[dict[str, Any]]:
    result = run_study(config, out_dir, **run_kw)
    base, treat = config.baseline, "grr"
    rows: list[dict[str, Any]] = []
    for filt in config.filters:
        vb = per_run_values(result.runs(filt, base), analysis)
        vt = per_run_values(result.runs(filt, treat), analysis)
        for metric in SWEEP_METRICS:
            of = {"pose_error_std": "rms_pose_error", "feature_error_std": "rms_feature_error"}
            seed = int(stable_hash([config.seed, filt, metric, point], 8), 16)
            kw: dict[str, Any] = {"seed": seed, "n_boot": analysis.n_boot}
            kw["confidence"] = analysis.confidence
            if metric in of:
                pr = paired_spread_difference(vt[of[metric]], vb[of[metric]], **kw)
            else:
                pr = paired_mean_difference(vt[metric], vb[metric], **kw)
            rows.append(
                {
                    **point,
                    "filter": filt,
                    "metric": metric,
                    "baseline": base,
                    "baseline_value": pr.baseline,
                    "treatment_value": pr.treatment,
                    "diff": pr.diff,
                    "rel_change": pr.rel,
                    "rel_ci_low": pr.rel_low,
                    "rel_ci_high": pr.rel_high,
                    "p_value": pr.p,
                    "test": pr.test,
                    "n": pr.n,
                    "config_hash": config.config_hash(),
                }
            )
    return rows


SWEEP_COLUMNS: tuple[str, ...] = (
    "part",
    "group_fraction",
    "evenness",
    "motion_scale",
    "sensor_scale",
    "filter",
    "metric",
    "baseline",
    "baseline_value",
    "treatment_value",
    "diff",
    "rel_change",
    "rel_ci_low",
    "rel_ci_high",
    "p_value",
    "test",
    "n",
    "config_hash",
)


def sweep_configs(base: StudyConfig) -> list[tuple[dict[str, Any], StudyConfig]]:
    """Every sweep point: ``(point description, its configuration)``."""
    if "grr" not in base.resamplers:
        raise ValueError("--sweep compares GRR against the baseline: include grr in --resamplers")
    baseline = "rsr" if "rsr" in base.resamplers else next(r for r in base.resamplers if r != "grr")
    pair = (baseline, "grr")
    grr_base = dict(base.resampler_params.get("grr", {}))
    points: list[tuple[dict[str, Any], StudyConfig]] = []
    keep = {k: v for k, v in base.resampler_params.items() if k in pair and k != "grr"}
    for gf in GROUP_FRACTIONS:
        for ev in EVENNESS:
            params = {**grr_base, "group_fraction": gf, "evenness": ev}
            params.pop("depth", None)
            cfg = dataclasses.replace(
                base, resamplers=pair, resampler_params={**keep, "grr": params}
            )
            point = {"part": "grr_params", "group_fraction": gf, "evenness": ev,
                     "motion_scale": 1.0, "sensor_scale": 1.0}  # fmt: skip
            points.append((point, cfg))
    base_pair = {k: v for k, v in base.resampler_params.items() if k in pair}
    for regime in NOISE_REGIMES:
        cfg = dataclasses.replace(
            base,
            resamplers=pair,
            resampler_params=base_pair,
            sim=noise_overrides(base, regime.motion, regime.sensor),
        )
        point = {"part": "noise", "group_fraction": grr_base.get("group_fraction", 0.2),
                 "evenness": grr_base.get("evenness", 0.3), "motion_scale": regime.motion,
                 "sensor_scale": regime.sensor}  # fmt: skip
        points.append((point, cfg))
    return points


def _csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(SWEEP_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(
            {
                k: ("" if isinstance(v, float) and not np.isfinite(v) else
                    (format(v, ".10g") if isinstance(v, float) else v))
                for k, v in r.items()
            }
        )  # fmt: skip
    return buf.getvalue()


def _grid(rows: Sequence[dict[str, Any]], metric: str, part: str, rk: str, ck: str,
          rvals: Sequence[float], cvals: Sequence[float], filt: str
          ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    vals = np.full((len(rvals), len(cvals)), np.nan)
    ps = np.full_like(vals, np.nan)
    for r in rows:
        if r["part"] != part or r["metric"] != metric or r["filter"] != filt:
            continue
        i, j = list(rvals).index(r[rk]), list(cvals).index(r[ck])
        vals[i, j] = r["rel_change"]
        ps[i, j] = r["p_value"]
    return vals, ps


def run_sweep(
    base: StudyConfig,
    out_dir: str | Path,
    analysis: Analysis | None = None,
    overwrite: bool = False,
    plots: bool = True,
    **run_kw: Any,
) -> list[dict[str, Any]]:
    """Run every sweep point (resuming finished runs) and write the sweep outputs
    (``out_dir`` holding another study's outputs, or being written by another process: as
    :func:`grr_env.study.compare.compare`); ``plots=False`` draws no heat maps."""
    with lock_out_dir(out_dir):
        return _run_sweep(base, Path(out_dir), analysis or Analysis(), overwrite, plots, run_kw)


def _run_sweep(
    base: StudyConfig,
    out: Path,
    a: Analysis,
    overwrite: bool,
    plots: bool,
    run_kw: dict[str, Any],
) -> list[dict[str, Any]]:
    base.validate_names()
    claim(out, "sweep", base, overwrite=overwrite)
    rows: list[dict[str, Any]] = []
    for point, cfg in sweep_configs(base):
        rows.extend(_point_rows(cfg, out, a, point, **run_kw))
    atomic_write_text(out / "sweep.csv", _csv(rows))
    filt = base.filters[0]
    figures = []
    heat_maps = (
        ("rms_pose_error", "sweep.png", "RMS pose error"),
        ("rms_feature_error", "sweep_feature.png", "RMS feature error"),
    )
    for metric, fname, label in heat_maps if plots else ():
        g_vals, g_ps = _grid(rows, metric, "grr_params", "evenness", "group_fraction",
                             EVENNESS, GROUP_FRACTIONS, filt)  # fmt: skip
        n_vals, n_ps = _grid(rows, metric, "noise", "motion_scale", "sensor_scale",
                             MOTION_SCALES, SENSOR_SCALES, filt)  # fmt: skip
        panels = [
            (f"GRR vs RSR, {label}: rows evenness, cols group fraction",
             [f"evenness {e:g}" for e in EVENNESS],
             [f"fraction {g:g}" for g in GROUP_FRACTIONS], g_vals, g_ps),
            (f"GRR vs RSR, {label}: noise regime",
             [f"motion ×{m:g}" for m in MOTION_SCALES],
             [f"sensor ×{s:g}" for s in SENSOR_SCALES], n_vals, n_ps),
        ]  # fmt: skip
        figures.append(sweep_figure(panels, out / fname, label))
    atomic_write_text(out / "sweep.md", _markdown(base, rows, figures))
    publish(out, "sweep", base, ["sweep.csv", "sweep.md", *(Path(f).name for f in figures)])
    return rows


def _markdown(base: StudyConfig, rows: Sequence[dict[str, Any]], figures: Sequence[str]) -> str:
    lines = [
        "# Sweep: GRR parameters and noise regime (GRR vs baseline, paired over seeds)",
        "",
        f"World `{base.world}`, route `{base.route}`, {base.particles} particles, {base.runs} "
        "runs per point. Change = GRR / baseline − 1 with a bootstrap 95% CI; p: Wilcoxon "
        "signed-rank (means) or sign-flip permutation (stds).",
        "",
        "| part | group fraction | evenness | motion × | sensor × | metric | baseline | GRR | "
        "change [95% CI] | p |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def f(x: float) -> str:
        return "–" if not np.isfinite(x) else f"{x:.4f}"

    def pct(x: float) -> str:
        return "–" if not np.isfinite(x) else f"{x * 100:+.1f}%"

    for r in rows:
        lines.append(
            f"| {r['part']} | {r['group_fraction']:g} | {r['evenness']:g} | "
            f"{r['motion_scale']:g} | {r['sensor_scale']:g} | {r['metric']} | "
            f"{f(r['baseline_value'])} | {f(r['treatment_value'])} | {pct(r['rel_change'])} "
            f"[{pct(r['rel_ci_low'])}, {pct(r['rel_ci_high'])}] | "
            f"{'–' if not np.isfinite(r['p_value']) else format(r['p_value'], '.2g')} |"
        )
    lines += ["", *[f"![{fig}]({fig})" for fig in figures]]
    return "\n".join(lines) + "\n"
