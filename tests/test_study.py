"""The comparison harness: keys, resume after SIGKILL, executor equivalence, stats, CLI errors.

Runs use a small square room (12 m x 12 m, 16 landmarks, a 24 m loop), few particles and at most
a few dozen replayed steps, so the whole file stays fast.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grr_env.study import StudyConfig, compare, run_seeds, run_study
from grr_env.study.aggregate import Analysis
from grr_env.study.config import stable_hash
from grr_env.study.report import CSV_COLUMNS, deterministic_csv
from grr_env.study.runner import TIMING_KEYS, load_study
from grr_env.study.stats import paired_mean_difference, paired_spread_difference, wilcoxon_p
from grr_env.study.store import Record, RunStore
from grr_env.study.sweep import NOISE_REGIMES, noise_overrides, run_sweep, sweep_configs
from tests.conftest import Cli

ROOT = Path(__file__).resolve().parents[1]


def _room() -> dict[str, object]:
    side = 12.0
    walls = [[0, 0, side, 0], [side, 0, side, side], [side, side, 0, side], [0, side, 0, 0]]
    ring = [(2.0 + 8.0 * i / 4, 2.0) for i in range(4)]
    ring += [(10.0, 2.0 + 8.0 * i / 4) for i in range(4)]
    ring += [(10.0 - 8.0 * i / 4, 10.0) for i in range(4)]
    ring += [(2.0, 10.0 - 8.0 * i / 4) for i in range(4)]
    square = [(3, 3), (9, 3), (9, 9), (3, 9), (3, 3.5)]
    route = []
    for (x0, y0), (x1, y1) in itertools.pairwise(square):
        for k in range(12):
            route.append([x0 + (x1 - x0) * k / 12, y0 + (y1 - y0) * k / 12])
    return {
        "name": "room",
        "bounds": [0, side, 0, side],
        "walls": walls,
        "landmarks": [list(p) for p in ring],
        "routes": {"loop": route[1:]},
        "start_pose": [3.0, 3.0, 0.0],
    }


def _config(world_path: str, **kw: object) -> StudyConfig:
    base: dict[str, object] = {
        "world": world_path,
        "route": "loop",
        "particles": 10,
        "runs": 4,
        "max_steps": 30,
    }
    base.update(kw)
    return StudyConfig(**base)  # type: ignore[arg-type]


FAST = Analysis(n_boot=300)


def _cli_args(world_path: str, out: Path, runs: int = 4) -> list[str]:
    return [
        "compare", "--world", world_path, "--route", "loop", "--particles", "10",
        "--runs", str(runs), "--max-steps", "30", "--bootstrap", "300", "--no-plots",
        "--out", str(out),
    ]  # fmt: skip


def _records_equal(a: dict[Any, list[Record]], b: dict[Any, list[Record]]) -> None:
    assert a.keys() == b.keys()
    for combo in a:
        for ra, rb in zip(a[combo], b[combo], strict=True):
            keys = set(ra) - set(TIMING_KEYS)
            assert keys == set(rb) - set(TIMING_KEYS)
            for k in keys:
                np.testing.assert_array_equal(ra[k], rb[k], err_msg=f"{combo} {k}")


# --------------------------------------------------------------------------- configuration


def test_run_seeds_depend_only_on_study_seed_and_index() -> None:
    assert run_seeds(0, 3) == run_seeds(0, 3)
    assert len({run_seeds(0, i) for i in range(50)}) == 50
    assert run_seeds(0, 1) != run_seeds(1, 1)
    sim, flt = run_seeds(7, 0)
    assert sim != flt and sim >= 0 and flt >= 0


def test_config_hash_separates_configurations(world_path: str) -> None:
    c = _config(world_path)
    assert c.config_hash() == _config(world_path).config_hash()
    # what shapes the traces or the filters changes the hash ...
    for change in (
        {"particles": 12},
        {"seed": 1},
        {"max_steps": 31},
        {"sim": {"sigma_r": 0.2}},
        {"resample_threshold": 0.5},
        {"route": "loop", "world": "paper"},
    ):
        assert dataclasses.replace(c, **change).config_hash() != c.config_hash(), change
    # ... the run count and the choice of resamplers do not (runs are reused), but a
    # resampler's parameters change its run keys, and only its own
    assert dataclasses.replace(c, runs=9).config_hash() == c.config_hash()
    g = dataclasses.replace(c, resampler_params={"grr": {"evenness": 0.5}})
    assert g.config_hash() == c.config_hash()
    assert g.run_key("fastslam2", "grr", 0) != c.run_key("fastslam2", "grr", 0)
    assert g.run_key("fastslam2", "rsr", 0) == c.run_key("fastslam2", "rsr", 0)
    assert stable_hash({"a": 1, "b": [1.0, 2]}) == stable_hash({"b": [1.0, 2], "a": 1})


def test_world_content_is_part_of_the_hash(world_path: str, tmp_path: Path) -> None:
    data = _room()
    data["landmarks"][0] = [2.5, 2.0]  # type: ignore[index]
    other = tmp_path / "room.json"
    other.write_text(json.dumps(data))
    assert _config(str(other)).config_hash() != _config(world_path).config_hash()


def test_different_configurations_never_mix(world_path: str, tmp_path: Path) -> None:
    a = _config(world_path, runs=2, max_steps=12)
    b = dataclasses.replace(a, seed=5)
    ra = run_study(a, tmp_path, workers=1, progress=False)
    rb = run_study(b, tmp_path, workers=1, progress=False)
    dirs = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert dirs == sorted([a.config_hash(), b.config_hash()])
    pa = ra.runs("fastslam2", "rsr")[0]["pose_error"]
    pb = rb.runs("fastslam2", "rsr")[0]["pose_error"]
    assert not np.array_equal(pa, pb)
    # more runs of `a` reuse its two finished ones and compute only the new one
    more = run_study(dataclasses.replace(a, runs=3), tmp_path, workers=1, progress=False)
    assert more.n_run_now == 2  # one new run index x two resamplers
    np.testing.assert_array_equal(more.runs("fastslam2", "rsr")[0]["pose_error"], pa)
    again = run_study(a, tmp_path, workers=1, progress=False)
    assert again.n_run_now == 0


def test_paired_runs_replay_the_same_trace(world_path: str, tmp_path: Path) -> None:
    res = run_study(_config(world_path, runs=1), tmp_path, workers=1, progress=False)
    r, g = res.runs("fastslam2", "rsr")[0], res.runs("fastslam2", "grr")[0]
    np.testing.assert_array_equal(r["times"], g["times"])
    np.testing.assert_array_equal(r["n_seen"], g["n_seen"])  # same observations
    assert np.isnan(r["grr_selected"]).all() and np.isfinite(g["grr_selected"]).all()
    assert r["ancestors"].shape == (30, 10)
    assert "frame_poses" in g and g["frame_poses"].shape == (10, 3)


# --------------------------------------------------------------------------- store


def test_store_writes_atomically_and_cleans_dead_temporaries(
    world_path: str, tmp_path: Path
) -> None:
    cfg = _config(world_path)
    store = RunStore(tmp_path, cfg)
    store.save("k1", {"a": np.arange(3), "s": np.asarray(2.5)})
    got = store.load("k1")
    np.testing.assert_array_equal(got["a"], [0, 1, 2])
    assert float(got["s"]) == 2.5
    assert [p.name for p in store.dir.iterdir() if p.name.endswith(".tmp.npz")] == []
    # a temporary left by a killed writer (pid that cannot exist) is neither a record nor kept
    stale = store.dir / ".k2.999999999.tmp.npz"
    stale.write_bytes(b"partial")
    assert not RunStore(tmp_path, cfg).done("k2")
    assert not stale.exists()
    with pytest.raises(ValueError, match="run key"):
        store.path("../x")


# --------------------------------------------------------------------------- resume, executors


SLOW_SCRIPT = """
import sys, time
import grr_env.cli as cli
import grr_env.study.runner as runner
cli.BUILTIN_COMMANDS = ("grr_env.study.cli",)
delay = float(sys.argv[1])
orig = runner.run_seed
def slow_run_seed(task):
    out = orig(task)
    time.sleep(delay)
    return out
runner.run_seed = slow_run_seed
sys.exit(cli.main(sys.argv[2:]))
"""


def test_resume_after_sigkill_gives_the_uninterrupted_summary(
    world_path: str, tmp_path: Path, cli: Cli
) -> None:
    runs = 6
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [*_cli_args(world_path, killed, runs), "--workers", "1"]
    log = tmp_path / "stderr.txt"
    with open(log, "wb") as err:
        proc = subprocess.Popen(
            [sys.executable, "-c", SLOW_SCRIPT, "0.4", *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    cfg = _config(world_path, runs=runs)
    run_dir = killed / "runs" / cfg.config_hash()
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if run_dir.exists() and len(list(run_dir.glob("*.npz"))) >= 2:
                break
            if proc.poll() is not None:
                break
            time.sleep(0.02)
        assert proc.poll() is None, f"the study ended before the kill: {log.read_text()}"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    finished = len(list(run_dir.glob("*.npz")))
    assert 2 <= finished < 2 * runs
    assert not (killed / "summary.csv").exists()

    assert cli(args) == 0  # resume
    full = tmp_path / "full"
    assert cli([*_cli_args(world_path, full, runs), "--workers", "1"]) == 0
    a = deterministic_csv((killed / "summary.csv").read_text())
    b = deterministic_csv((full / "summary.csv").read_text())
    assert a == b
    _records_equal(load_study(cfg, killed).records, load_study(cfg, full).records)


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[str]:
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_executors_give_identical_results(
    world_path: str, tmp_path: Path, dask_cluster: str
) -> None:
    cfg = _config(world_path, runs=3, max_steps=20)
    inline = compare(cfg, tmp_path / "inline", analysis=FAST, workers=1, plots=False)
    procs = compare(cfg, tmp_path / "procs", analysis=FAST, workers=2, plots=False)
    dask = compare(cfg, tmp_path / "dask", analysis=FAST, scheduler=dask_cluster, plots=False)
    ref = deterministic_csv(inline.summary_csv.read_text())
    assert deterministic_csv(procs.summary_csv.read_text()) == ref
    assert deterministic_csv(dask.summary_csv.read_text()) == ref
    _records_equal(inline.result.records, procs.result.records)
    _records_equal(inline.result.records, dask.result.records)


# --------------------------------------------------------------------------- outputs


def test_summary_files_layout(world_path: str, tmp_path: Path) -> None:
    res = compare(_config(world_path, runs=3), tmp_path, analysis=FAST, workers=1)
    rows = list(csv.DictReader(io.StringIO(res.summary_csv.read_text())))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert {"metric", "resampler", "mean", "std", "n"} <= set(rows[0])
    values = {(r["metric"], r["resampler"]) for r in rows if r["kind"] == "value"}
    for metric in ("rms_pose_error", "pose_error_std", "rms_feature_error", "eep_mean", "failures"):
        assert {(metric, "rsr"), (metric, "grr")} <= values
    diffs = [r for r in rows if r["kind"] == "paired_difference"]
    assert {r["resampler"] for r in diffs} == {"grr-rsr"}
    d = next(r for r in diffs if r["metric"] == "rms_pose_error")
    assert float(d["ci_low"]) <= float(d["mean"]) <= float(d["ci_high"])
    assert 0.0 <= float(d["p_value"]) <= 1.0 and d["n"] == "3"
    assert float(d["paper"]) == pytest.approx(-0.327)
    # the value row's mean is the mean over runs of the per-run RMS
    rec = res.result.runs("fastslam2", "rsr")
    per_run = [math.sqrt(np.mean(r["pose_error"] ** 2)) for r in rec]
    row = next(r for r in rows if r["metric"] == "rms_pose_error" and r["resampler"] == "rsr")
    assert float(row["mean"]) == pytest.approx(np.mean(per_run), rel=1e-9)
    assert float(row["std"]) == pytest.approx(np.std(per_run, ddof=1), rel=1e-9)
    md = res.summary_md.read_text()
    assert "Table III" in md and "0.3454" in md and "-32.7%" in md
    for fig in ("pose_error.png", "feature_error.png", "nees.png", "diversity.png",
                "grr_frame.png"):  # fmt: skip
        assert (tmp_path / fig).stat().st_size > 1000, fig


def test_sweep_points_and_outputs(world_path: str, tmp_path: Path) -> None:
    base = _config(world_path, runs=2, max_steps=12, particles=8)
    points = sweep_configs(base)
    assert len(points) == 9 + len(NOISE_REGIMES)
    # the baseline's runs are shared by all GRR-parameter points
    grr_pts = [c for p, c in points if p["part"] == "grr_params"]
    assert len({c.run_key("fastslam2", "rsr", 0) for c in grr_pts}) == 1
    assert len({c.run_key("fastslam2", "grr", 0) for c in grr_pts}) == 9
    paper_case = next(
        c for p, c in points if p["part"] == "noise" and p["motion_scale"] > 1 > p["sensor_scale"]
    )
    sim = paper_case.sim_config()
    default = base.sim_config()
    assert sim.sigma_v > default.sigma_v and sim.sigma_r < default.sigma_r
    assert noise_overrides(base, 1.0, 1.0)["sigma_r"] == default.sigma_r
    rows = run_sweep(base, tmp_path, FAST, workers=1, progress=False)
    assert len(rows) == len(points) * 6
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    assert (tmp_path / "sweep.csv").read_text().startswith("part,group_fraction")


# --------------------------------------------------------------------------- paired statistics


def test_paired_statistics_hand_cases() -> None:
    y = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    x = y - 0.5  # every pair 0.5 lower
    r = paired_mean_difference(x, y, seed=1, n_boot=2000)
    assert r.diff == pytest.approx(-0.5)
    assert (r.diff_low, r.diff_high) == pytest.approx((-0.5, -0.5))  # constant differences
    assert r.rel == pytest.approx(3.5 / 4.0 - 1.0)
    assert r.p == pytest.approx(0.015625)  # exact: 2 / 2**7
    assert r.n == 7
    # zero differences: p = 1, no warnings or NaN
    assert wilcoxon_p(y, y) == 1.0
    assert paired_mean_difference(y, y).p == 1.0
    # NaN pairs are dropped
    r2 = paired_mean_difference(np.append(x, np.nan), np.append(y, 3.0), seed=1, n_boot=2000)
    assert r2.n == 7 and r2.diff == pytest.approx(-0.5)
    # reproducible with the seed
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=20), rng.normal(size=20)
    assert paired_mean_difference(a, b, seed=3) == paired_mean_difference(a, b, seed=3)
    lo, hi = paired_mean_difference(a, b, seed=3).diff_low, paired_mean_difference(a, b).diff_high
    assert lo < float(np.mean(a - b)) < hi


def test_paired_spread_difference() -> None:
    rng = np.random.default_rng(2)
    y = rng.normal(0.0, 1.0, 40)
    x = 0.3 * y  # much less spread, perfectly paired
    r = paired_spread_difference(x, y, seed=0, n_boot=2000)
    assert r.diff == pytest.approx(np.std(x, ddof=1) - np.std(y, ddof=1))
    assert r.rel == pytest.approx(-0.7)
    assert r.diff_high < 0 and r.p < 0.01 and r.test == "sign-flip"
    same = paired_spread_difference(y, y, seed=0, n_boot=500)
    assert same.diff == 0.0 and same.p == 1.0


# --------------------------------------------------------------------------- CLI


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--world", "nowhere"], "unknown world 'nowhere'"),
        (["--resamplers", "rsr,bogus"], "unknown resampler 'bogus'; valid:"),
        (["--filter", "fastslam9"], "unknown filter 'fastslam9'; valid:"),
        (["--route", "nope"], "unknown route 'nope'"),
        (["--particles", "0"], "expected an integer >= 1"),
        (["--runs", "many"], "expected an integer"),
        (["--evenness", "1.5"], "expected a number in (0, 1]"),
        (["--workers", "-2"], "expected an integer >= 1"),
        (["--resamplers", "rsr", "--evenness", "0.2"], "add grr to --resamplers"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclude each other"),
    ],
)
def test_bad_cli_input_exits_2_with_a_clear_message(
    cli: Cli, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
    message: str,
) -> None:  # fmt: skip
    args = ["compare", "--out", str(tmp_path), "--runs", "1", "--max-steps", "5", *extra]
    with pytest.raises(SystemExit) as exc:
        cli(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    if "resampler 'bogus'" in message:
        assert "grr" in err and "rsr" in err and "systematic" in err
    if "world" in message:
        assert "paper" in err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
