"""The weight-CV calibration of the noise regime (grr_env.study.calibrate)."""

from __future__ import annotations

import dataclasses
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


def test_regime_point_rows_and_markdown(tmp_path: Path) -> None:
    """One regime point on a short paper-world study with the residual base: GRR is compared
    with both RSR and the base; the paired differences are those of the per-run RMS; the
    markdown has the point's line."""
    from grr_env.study import regimes
    from grr_env.study.aggregate import Analysis, per_run_values
    from grr_env.study.runner import load_study

    cfg = regimes._study("fastslam2", None, 1.0, 1.0, "residual", runs=3, max_steps=40)
    assert cfg.resamplers == ("rsr", "residual", "grr")
    assert cfg.params_for("grr") == {"base": "residual"}
    cfg = dataclasses.replace(cfg, particles=20)
    point = {"filter": "fastslam2", "resampling": "every step", "noise": "default",
             "motion_scale": 1.0, "sensor_scale": 1.0}  # fmt: skip
    rows = regimes._point_rows(cfg, point, "residual", tmp_path, Analysis(n_boot=200), workers=1)
    by = {(r["metric"], r["of"]): r for r in rows}
    vals = {
        r: per_run_values(load_study(cfg, tmp_path).runs("fastslam2", r), Analysis(n_boot=200))
        for r in cfg.resamplers
    }
    for ref in ("rsr", "residual"):
        d = by[("rms_pose_error", f"grr-{ref}")]
        want = float(np.mean(vals["grr"]["rms_pose_error"] - vals[ref]["rms_pose_error"]))
        assert d["mean"] == pytest.approx(want) and d["n"] == 3
    assert by[("weight_cv", "residual")]["mean"] == pytest.approx(
        float(np.mean(vals["residual"]["weight_cv"]))
    )
    md = regimes.markdown(rows, ["calibrated: x"], "python -m grr_env.study.regimes", 3)
    line = next(ln for ln in md.splitlines() if ln.startswith("| fastslam2 | every step"))
    assert line.count("|") == md.splitlines()[14].count("|") == 15
    assert "residual" in line and "- calibrated: x" in md
    csv_text = regimes.rows_to_csv(rows)
    assert csv_text.splitlines()[0].startswith("filter,resampling,noise")
    assert len(csv_text.splitlines()) == len(rows) + 1


def test_regime_map_keeps_the_other_filters_rows(tmp_path: Path) -> None:
    from grr_env.study import regimes

    row = {"filter": "fastslam2", "resampling": "every step", "noise": "default",
           "motion_scale": 1.0, "sensor_scale": 1.0, "base": "rsr", "metric": "weight_cv",
           "of": "rsr", "kind": "value", "mean": 0.6, "std": 0.02, "n": 20}  # fmt: skip
    (tmp_path / "regimes.csv").write_text(regimes.rows_to_csv([row]))
    cal = "calibrated noise for weight CV 0.284 (fastslam2, RSR, ...)"
    (tmp_path / "regimes.md").write_text(regimes.markdown([row], [cal], "cmd2", 20))
    (tmp_path / "command.txt").write_text("cmd2\n")
    rows, cals, cmds = regimes._previous(tmp_path, ("fastslam1",))
    assert len(rows) == 1 and rows[0]["mean"] == 0.6 and rows[0]["n"] == 20
    assert math.isnan(rows[0]["ci_low"]) and cals == [cal] and cmds == ["cmd2"]
    assert regimes._previous(tmp_path, ("fastslam2",)) == ([], [], [])
