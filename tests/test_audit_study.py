"""Audit of the study harness's integrity: damaged records the layout check must catch, one
writer per output folder, interrupted figure writes, CLI values that would silently switch the
analysis off, and conflicting flags.

Same small room world as ``tests/test_study.py`` (10 particles, at most 30 steps per run).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grr_env.study import compare, run_study
from grr_env.study.aggregate import Analysis
from grr_env.study.records import check
from grr_env.study.runner import TIMING_KEYS, load_study
from grr_env.study.store import RunStore
from grr_env.study.sweep import run_sweep
from tests.conftest import Cli
from tests.test_study import SLOW_SCRIPT, _cli_args, _config
from tests.test_study_integrity import _rewrite, _run_dir

ROOT = Path(__file__).resolve().parents[1]
FAST = Analysis(n_boot=300)
GRR3 = "fastslam2__grr-default__r0003.npz"




def _set(name: str, index: Any, value: Any, dtype: Any = None) -> Callable[[dict[str, Any]], None]:
    def change(rec: dict[str, Any]) -> None:
        a = rec[name].astype(dtype) if dtype is not None else rec[name].copy()
        a[index] = value
        rec[name] = a

    return change


# --------------------------------------------------------------------------- record layout

# Each of these was accepted by the old check: silently summarised (NaN dropped by the nan-means,
# a negative ancestor index wrapping around, a missing array counted as a run without that
# value) or crashing the summary with a traceback.
DAMAGES: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("negative_ancestor", _set("ancestors", (5, 2), -1), "ancestors holds indices outside"),
    ("ancestor_too_big", _set("ancestors", (5, 2), 99), "ancestors holds indices outside"),
    ("ancestors_nan", _set("ancestors", (5, 2), np.nan, float), "ancestors has dtype float64"),
    ("distinct_nan", _set("distinct", 5, np.nan, float), "distinct has dtype float64"),
    ("resampled_nan", _set("resampled", 5, np.nan, float), "resampled has dtype float64"),
    ("n_seen_negative", _set("n_seen", 3, -5), "n_seen holds values outside [0, 16]"),
    ("no_weight_cv", lambda r: r.pop("weight_cv"), "missing weight_cv"),
    ("no_feature_rms", lambda r: r.pop("feature_rms"), "missing feature_rms"),
    ("times_2d", lambda r: r.__setitem__("times", r["times"][:, None]), "times has shape"),
    ("pose_cov_short", lambda r: r.__setitem__("pose_cov", r["pose_cov"][:, :2]), "pose_cov"),
    ("run_index", lambda r: r.__setitem__("run_index", np.asarray(0)), "run_index is 0"),
    (
        "pose_error_text",
        lambda r: r.__setitem__("pose_error", r["pose_error"].astype(str)),
        "pose_error has dtype <U",
    ),
]


@pytest.mark.parametrize(("kind", "change", "reason"), DAMAGES, ids=[d[0] for d in DAMAGES])
def test_a_record_that_breaks_the_layout_is_rejected_and_recomputed(
    world_path: str,
    clean_study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    kind: str,
    change: Callable[[dict[str, Any]], None],
    reason: str,
) -> None:
    cfg = _config(world_path)
    out = tmp_path / "d"
    shutil.copytree(clean_study, out)
    _rewrite(_run_dir(out, cfg) / GRR3, change)
    capsys.readouterr()
    res = run_study(cfg, out, workers=1, progress=False)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "rejected" in ln]
    assert len(lines) == 1 and GRR3 in lines[0] and reason in lines[0], lines
    assert res.n_run_now == 1
    clean = load_study(cfg, clean_study).runs("fastslam2", "grr")[3]
    got = res.runs("fastslam2", "grr")[3]
    for k in set(clean) - set(TIMING_KEYS):
        np.testing.assert_array_equal(got[k], clean[k], err_msg=k)


def test_check_names_a_malformed_record_instead_of_raising(
    world_path: str, clean_study: Path
) -> None:
    cfg = _config(world_path)
    rec = RunStore(clean_study, cfg).load("fastslam2__grr-default__r0003")
    rec["times"] = np.asarray(["a"] * 30)
    why = check(rec, cfg.record_key("fastslam2", "grr", 3), n_particles=10)
    assert why is not None and "times" in why


def test_a_record_moved_away_by_another_process_while_rejecting_is_absent(
    world_path: str, clean_study: Path, tmp_path: Path
) -> None:
    cfg = _config(world_path)
    out = tmp_path / "d"
    shutil.copytree(clean_study, out)
    path = _run_dir(out, cfg) / GRR3
    shutil.copyfile(_run_dir(out, cfg) / "fastslam2__grr-default__r0000.npz", path)  # damaged
    store = RunStore(out, cfg)
    real_load = store.load

    def load_then_moved_by_another_reader(key: str) -> dict[str, Any]:
        rec = real_load(key)
        os.replace(path, tmp_path / "moved.npz")  # the other process rejects it first
        return rec

    store.load = load_then_moved_by_another_reader  # type: ignore[method-assign]
    warned: list[str] = []
    assert (
        store.load_checked(GRR3[:-4], cfg.record_key("fastslam2", "grr", 3), warned.append) is None
    )
    assert len(warned) == 1 and "rejected record" in warned[0] and GRR3 in warned[0]


# --------------------------------------------------------------------------- one writer


def test_a_second_process_on_the_same_out_is_refused_and_a_killed_one_leaves_no_lock(
    world_path: str, tmp_path: Path, cli: Cli, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    runs = 6
    args = [*_cli_args(world_path, out, runs), "--workers", "1", "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = tmp_path / "stderr.txt"
    with open(log, "wb") as log_fh:
        proc = subprocess.Popen(
            [sys.executable, "-c", SLOW_SCRIPT, "0.5", *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=log_fh,
        )
    run_dir = _run_dir(out, _config(world_path, runs=runs))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if run_dir.exists() and any(run_dir.glob("*.npz")):
                break
            time.sleep(0.02)
        assert proc.poll() is None, f"the first study ended too soon: {log.read_text()}"
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            cli(args)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "being written by another grr-slam process" in err and str(proc.pid) in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert proc.poll() is None  # the refused one touched nothing the first one needs
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # the kernel released the killed holder's lock: the study resumes
    assert cli(args) == 0
    assert "6 paired runs (12 filter runs" in capsys.readouterr().out


# --------------------------------------------------------------------------- figures, temporaries


def test_an_interrupted_figure_leaves_no_partial_file_and_dead_temporaries_go(
    world_path: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from matplotlib.figure import Figure

    cfg = _config(world_path, runs=2, max_steps=12)
    out = tmp_path / "out"
    out.mkdir()
    stale = out / ".summary.csv.999999999.tmp"  # left by a writer killed mid-summary
    stale.write_text("metric,partial")
    real = Figure.savefig

    def interrupted(self: Figure, fname: Any, *a: Any, **kw: Any) -> None:
        with open(fname, "wb") as fh:
            fh.write(b"\x89PNG partial")
        raise KeyboardInterrupt  # Ctrl-C while the figure is being written

    monkeypatch.setattr(Figure, "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        compare(cfg, out, analysis=FAST, workers=1, plots=True)
    assert sorted(p.name for p in out.glob("*.png")) == []
    assert [p.name for p in out.iterdir() if p.name.endswith(".tmp")] == []
    monkeypatch.setattr(Figure, "savefig", real)
    res = compare(cfg, out, analysis=FAST, workers=1, plots=True)
    assert res.figures and all((out / f).read_bytes()[:4] == b"\x89PNG" for f in res.figures)


def test_overwrite_gets_past_a_damaged_manifest(
    world_path: str, tmp_path: Path, cli: Cli, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = [*_cli_args(world_path, out, runs=1), "--max-steps", "8", "--workers", "1"]
    assert cli(args) == 0
    (out / "outputs.json").write_text('{"kind": "comp')  # killed mid-write by an old version
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "outputs.json is damaged" in err and "--overwrite" in err
    assert cli([*args, "--overwrite"]) == 0  # what the message advises works
    cfg = _config(world_path, runs=1, max_steps=8)
    assert json.loads((out / "outputs.json").read_text())["config_hash"] == cfg.config_hash()
    assert (out / "outputs.json.damaged").read_text() == '{"kind": "comp'
    # a manifest whose file list is not a list of names is damaged, not iterated
    (out / "outputs.json").write_text('{"kind": "compare", "files": "summary.md"}')
    with pytest.raises(SystemExit):
        cli(args)
    assert (out / "summary.md").exists()


# --------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--failure-min-error", "nan"], "argument --failure-min-error: expected a finite"),
        (["--failure-min-error", "inf"], "argument --failure-min-error: expected a finite"),
        (["--failure-min-error", "-1"], "argument --failure-min-error: expected a finite"),
        (["--failure-factor", "inf"], "argument --failure-factor: expected a finite number > 1"),
        (["--out", ""], "argument --out: expected a folder path"),
        (["--calibrate-runs", "3"], "--calibrate-runs: only used with --target-weight-cv"),
        (["--calibrate-axis", "sensor"], "--calibrate-axis: only used with --target-weight-cv"),
    ],
)
def test_values_that_would_switch_the_analysis_off_are_refused(
    cli: Cli,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)  # an empty --out used to mean the current folder
    out = tmp_path / "o"
    args = ["compare", "--out", str(out), "--runs", "1", "--max-steps", "5", "--particles", "4"]
    with pytest.raises(SystemExit) as exc:
        cli([*args, "--no-plots", "--workers", "1", "--no-progress", *extra])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (out / "runs").exists()
    assert not (tmp_path / "runs").exists() and not (tmp_path / "summary.csv").exists()


def test_analysis_refuses_non_finite_failure_settings() -> None:
    for kw in (
        {"failure_min_error": math.nan},
        {"failure_min_error": -0.5},
        {"failure_factor": math.inf},
        {"failure_window_s": math.inf},
    ):
        with pytest.raises(ValueError, match="finite"):
            Analysis(**kw)  # type: ignore[arg-type]


def test_sweep_honours_no_plots(world_path: str, tmp_path: Path, cli: Cli) -> None:
    out = tmp_path / "sweep"
    args = [*_cli_args(world_path, out, runs=2), "--max-steps", "8", "--sweep", "--workers", "1"]
    assert cli([*args, "--no-progress"]) == 0
    assert (out / "sweep.md").exists() and sorted(p.name for p in out.glob("*.png")) == []
    files = json.loads((out / "outputs.json").read_text())["files"]
    assert files == ["sweep.csv", "sweep.md"]
    rows = run_sweep(_config(world_path, runs=2, max_steps=8), out, FAST, workers=1, plots=True)
    assert rows and (out / "sweep.png").exists()
