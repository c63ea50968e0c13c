"""Find the noise regime whose RSR runs have a target weight CV (``compare --target-weight-cv``).

The paper reports a weight std / mean of 28.41 % for its RSR runs; this project's default
simulation gives about twice that (FastSLAM 2.0) or more (FastSLAM 1.0). :func:`calibrate`
searches **one noise scale** ``c`` along a fixed direction in the (motion, sensor) noise plane
and returns the scale whose RSR runs' mean :data:`~grr_env.study.diagnostics` ``weight_cv``
comes nearest the target. Only RSR runs are used and only the weight CV is targeted, so nothing
here looks at GRR or at any error metric.

Directions (``axis``), scale factors relative to the study's own simulation
(:func:`grr_env.study.sweep.noise_overrides`: motion scales ``sigma_v``, ``sigma_g``,
``sigma_omega``; sensor scales ``sigma_r``, ``sigma_b``; the filter is told the scaled noise):

* ``"ratio"`` (default): motion ×1/c, sensor ×c — a broader likelihood against a tighter
  proposal, the two pulling the CV the same way;
* ``"sensor"``: sensor ×c (motion ×1); ``"motion"``: motion ×c (sensor ×1).

Search. ``c`` in ``[c_min, c_max]`` (default ``[1/4, 4]``: beyond ×4 the default sensor noise
makes the simulator draw negative ranges near the sensor's minimum range), on ``log c``. The
CV need not be monotone along a direction (FastSLAM 2.0's proposal uses the observation, so a
noisier motion model does not simply spread the weights), so the search first scans a grid of
``grid`` points evenly spaced in ``log c`` (default 5: ×1/4, ×1/2, ×1, ×2, ×4), takes the
adjacent pair whose CVs bracket the target nearest ``c = 1`` (the least change to the study's
noise), and bisects inside it ``iterations`` times (default 4: ``log c`` to within
``ln 2 / 2**4 ≈ 0.043``, about ±2 % in ``c``). The point with the CV nearest the target is
chosen. When no pair brackets the target, the nearest grid point is chosen and flagged
(``bracketed = False``). Every evaluation is reported.
Each evaluation is a study of ``runs`` RSR runs (default 4) with every
other setting of the given configuration (first filter only), stored under
``DIR/calibration/`` and resumed like any study.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grr_env.study.config import StudyConfig
from grr_env.study.runner import run_study
from grr_env.study.store import atomic_write_text
from grr_env.study.sweep import noise_overrides

#: Search directions: ``c -> (motion scale, sensor scale)``.
AXES: dict[str, Any] = {
    "ratio": lambda c: (1.0 / c, c),
    "sensor": lambda c: (1.0, c),
    "motion": lambda c: (c, 1.0),
}


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate` chose and how.

    Attributes:
        target: the target weight CV.
        axis: the search direction (:data:`AXES`).
        scale: the chosen ``c``.
        motion: the motion noise scale it gives.
        sensor: the sensor noise scale it gives.
        weight_cv: mean weight CV of the RSR runs at the chosen scale.
        bracketed: the target lay between the CVs at the two ends of the range.
        evaluations: ``(c, motion, sensor, mean weight CV, std over runs)`` in search order.
        runs: RSR runs per evaluation; filter: the filter used.
    """

    target: float
    axis: str
    scale: float
    motion: float
    sensor: float
    weight_cv: float
    bracketed: bool
    evaluations: tuple[tuple[float, float, float, float, float], ...]
    runs: int
    filter: str

    def describe(self) -> str:
        """One line: what was chosen, for the terminal and the summary."""
        note = "" if self.bracketed else " (target not reached in the searched range: nearest)"
        return (
            f"calibrated noise for weight CV {self.target:g} ({self.filter}, RSR, "
            f"{self.runs} runs per point, axis {self.axis}): motion ×{self.motion:.4g}, "
            f"sensor ×{self.sensor:.4g} -> weight CV {self.weight_cv:.4f}{note}; "
            f"{len(self.evaluations)} evaluations"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        d = dataclasses.asdict(self)
        d["evaluations"] = [
            dict(zip(("scale", "motion", "sensor", "weight_cv", "weight_cv_std"), e, strict=True))
            for e in self.evaluations
        ]
        return d


def _mean_weight_cv(
    config: StudyConfig, motion: float, sensor: float, runs: int, out_dir: Path, **run_kw: Any
) -> tuple[float, float]:
    cfg = dataclasses.replace(
        config,
        filters=config.filters[:1],
        resamplers=("rsr",),
        resampler_params={},
        runs=runs,
        sim=noise_overrides(config, motion, sensor),
    )
    result = run_study(cfg, out_dir, **run_kw)
    per_run = np.array(
        [np.nanmean(np.asarray(r["weight_cv"])) for r in result.runs(cfg.filters[0], "rsr")]
    )
    return float(per_run.mean()), float(per_run.std(ddof=1)) if runs > 1 else float("nan")


def calibrate(
    config: StudyConfig,
    target: float,
    out_dir: str | Path,
    *,
    axis: str = "ratio",
    runs: int = 4,
    c_min: float = 0.25,
    c_max: float = 4.0,
    grid: int = 5,
    iterations: int = 4,
    **run_kw: Any,
) -> Calibration:
    """Search the noise scale whose RSR runs have mean weight CV ``target`` (module docstring).

    ``config``'s own ``sim`` is the base the scales multiply; ``run_kw`` go to
    :func:`grr_env.study.runner.run_study` (``workers``, ``scheduler``, ``progress``).
    """
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target weight CV must be a finite number > 0, got {target}")
    if axis not in AXES:
        raise ValueError(f"axis: unknown {axis!r}; valid: {', '.join(AXES)}")
    if runs < 2:
        raise ValueError(f"runs must be >= 2 (a mean and its spread), got {runs}")
    if not (0 < c_min < 1 < c_max and math.isfinite(c_max)):
        raise ValueError(f"need 0 < c_min < 1 < c_max, got {c_min}, {c_max}")
    if grid < 2:
        raise ValueError(f"grid must be >= 2 points, got {grid}")
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    store = Path(out_dir) / "calibration"
    evals: list[tuple[float, float, float, float, float]] = []

    def cv_at(log_c: float) -> float:
        c = math.exp(log_c)
        m, s = AXES[axis](c)
        try:
            mean, std = _mean_weight_cv(config, m, s, runs, store, **run_kw)
        except ValueError as exc:
            raise ValueError(
                f"calibration: the study at motion ×{m:.4g}, sensor ×{s:.4g} failed ({exc}); "
                "narrow the searched range"
            ) from exc
        evals.append((c, m, s, mean, std))
        return mean

    logs = np.linspace(math.log(c_min), math.log(c_max), grid)
    f = [cv_at(float(x)) - target for x in logs]
    brackets = [i for i in range(grid - 1) if f[i] * f[i + 1] <= 0]
    bracketed = bool(brackets)
    if bracketed:
        i = min(brackets, key=lambda j: min(abs(logs[j]), abs(logs[j + 1])))
        lo, hi, f_lo = float(logs[i]), float(logs[i + 1]), f[i]
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            f_mid = cv_at(mid) - target
            if f_mid == 0:
                break
            if (f_mid < 0) == (f_lo < 0):
                lo, f_lo = mid, f_mid
            else:
                hi = mid
    best = min(evals, key=lambda e: abs(e[3] - target))
    cal = Calibration(
        target=float(target), axis=axis, scale=best[0], motion=best[1], sensor=best[2],
        weight_cv=best[3], bracketed=bracketed, evaluations=tuple(evals), runs=runs,
        filter=config.filters[0],
    )  # fmt: skip
    atomic_write_text(store / "calibration.json", json.dumps(cal.to_dict(), indent=2) + "\n")
    return cal


def calibrated_config(config: StudyConfig, cal: Calibration) -> StudyConfig:
    """``config`` with the calibrated noise scales applied to its simulation."""
    return dataclasses.replace(config, sim=noise_overrides(config, cal.motion, cal.sensor))
