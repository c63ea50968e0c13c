"""The weight-CV calibration of the noise regime (grr_env.study.calibrate)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grr_env.study import calibrate as cal_mod
from grr_env.study.config import StudyConfig


def _fake_cv(monkeypatch: pytest.MonkeyPatch, fn: Any) -> list[tuple[float, float]]:
    calls: list[tuple[float, float]] = []

    def fake(config: Any, motion: float, sensor: float, runs: int, out: Path, **kw: Any) -> Any:
        calls.append((motion, sensor))
        return fn(motion, sensor), 0.01

    monkeypatch.setattr(cal_mod, "_mean_weight_cv", fake)
    return calls


def test_search_finds_the_scale_of_a_known_cv(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Along the ratio axis CV = 0.6 / c for c >= 1 and 0.6 sqrt(c) below (not monotone): the
    target 0.25 is bracketed only by the grid pair (2, 4), at c = 2.4 (motion x1/2.4,
    sensor x2.4); 4 bisections of [ln 2, ln 4] get c within 2.2 %."""

    def cv(m: float, s: float) -> float:
        c = s
        return 0.6 / c if c >= 1 else 0.6 * math.sqrt(c)

    calls = _fake_cv(monkeypatch, cv)
    cal = cal_mod.calibrate(StudyConfig(), 0.25, tmp_path)
    assert cal.bracketed and len(calls) == 9 and len(cal.evaluations) == 9
    assert cal.scale == pytest.approx(2.4, rel=0.022)
    assert (cal.motion, cal.sensor) == pytest.approx((1 / cal.scale, cal.scale))
    assert cal.weight_cv == min((e[3] for e in cal.evaluations), key=lambda v: abs(v - 0.25))
    saved = json.loads((tmp_path / "calibration" / "calibration.json").read_text())
    assert saved["scale"] == cal.scale and len(saved["evaluations"]) == 9
    assert "motion ×" in cal.describe() and "sensor ×" in cal.describe()


def test_the_bracket_nearest_the_studys_noise_wins(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """CV = 0.6 / c above 1 and 0.6 c^2 below: 0.2 is bracketed on both sides, at c = 3 and
    c = 0.577; the latter is nearer c = 1 in log terms (0.55 against 1.10)."""
    _fake_cv(monkeypatch, lambda m, s: 0.6 / s if s >= 1 else 0.6 * s * s)
    cal = cal_mod.calibrate(StudyConfig(), 0.2, tmp_path)
    assert cal.scale == pytest.approx(1 / math.sqrt(3), rel=0.022)


@pytest.mark.parametrize("axis", ["sensor", "motion"])
def test_single_axis_and_an_unreachable_target(
    axis: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _fake_cv(monkeypatch, lambda m, s: 0.6 * math.sqrt(m / s))
    cal = cal_mod.calibrate(StudyConfig(), 0.35, tmp_path, axis=axis)
    assert cal.bracketed
    want = (0.35 / 0.6) ** 2 if axis == "motion" else (0.6 / 0.35) ** 2
    assert (cal.motion if axis == "motion" else cal.sensor) == pytest.approx(want, rel=0.022)
    far = cal_mod.calibrate(StudyConfig(), 50.0, tmp_path, axis=axis)  # beyond every point
    assert not far.bracketed and len(far.evaluations) == 5 and "not reached" in far.describe()
    assert far.weight_cv == max(e[3] for e in far.evaluations)


def test_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="target weight CV"):
        cal_mod.calibrate(StudyConfig(), -1.0, tmp_path)
    with pytest.raises(ValueError, match="axis: unknown 'diag'; valid: ratio, sensor, motion"):
        cal_mod.calibrate(StudyConfig(), 0.3, tmp_path, axis="diag")
    with pytest.raises(ValueError, match="runs must be >= 2"):
        cal_mod.calibrate(StudyConfig(), 0.3, tmp_path, runs=1)


def test_real_rsr_runs_only_and_the_chosen_noise_is_applied(tmp_path: Path) -> None:
    """A short paper-world search: each evaluation is an RSR-only study whose mean weight_cv is
    what the search saw; the calibrated config carries the chosen noise scales."""
    cfg = StudyConfig(resamplers=("rsr", "grr"), max_steps=60, particles=20)
    cal = cal_mod.calibrate(cfg, 0.15, tmp_path, runs=2, grid=3, iterations=1, workers=1)
    assert len(cal.evaluations) == 4  # c = 1/4, 1, 4, then one bisection
    cvs = [e[3] for e in cal.evaluations]
    assert cvs[1] > cvs[2] and min(cvs[1], cvs[2]) <= 0.15 <= max(cvs[1], cvs[2])
    assert cal.bracketed and 1.0 < cal.evaluations[3][0] < 4.0
    runs = sorted((tmp_path / "calibration" / "runs").glob("*/*.npz"))
    assert len(runs) == 8 and all("__rsr-default__" in p.name for p in runs)
    out = cal_mod.calibrated_config(cfg, cal)
    base = cfg.sim_config()
    assert out.sim["sigma_r"] == pytest.approx(base.sigma_r * cal.sensor)
    assert out.sim["sigma_v"] == pytest.approx(base.sigma_v * cal.motion)
    assert np.isfinite(cal.weight_cv)
