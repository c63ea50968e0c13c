"""``grr-slam replay`` (grr_env.replay) on a small synthetic MRCLAM-format dataset and, where
present, on MRCLAM Dataset 7.

The synthetic dataset (:func:`make_replay_dataset`): one robot driving 30 s on a circle
(radius 1.5 m) among 6 landmarks, odometry at 10 Hz whose angular velocity is biased by
+0.03 rad/s (so dead reckoning drifts), Vicon-like ground truth at 20 Hz from the true motion,
sightings every 0.5 s of the landmarks within 4 m, with Gaussian noise of the documented model
(range 0.067 m, bearing 0.018 rad), plus a robot sighting and an unknown barcode.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

import grr_env.cli
from filters.motion import unicycle_step, wrap_angle
from grr_env.metrics import run_rms
from grr_env.replay import (
    DEAD_RECKONING,
    ReplayConfig,
    dead_reckoning_record,
    final_pass,
    load_trace,
    noise,
    parse_robots,
    replay_robot,
    resolve_noise,
    trace_fingerprint,
)
from grr_env.replay.mrclam import estimate_noise
from grr_env.replay.robust import registered_filter
from grr_env.replay.tum import read_tum
from grr_env.study.aggregate import Analysis
from grr_env.study.config import run_seeds
from grr_env.study.runner import replay
from grr_env.trace import Trace
from tests.test_mrclam import BARCODES, DATASET7, make_dataset

LANDMARKS = np.array([[0.0, 0.0], [2.5, 0.5], [-2.5, -0.5], [0.5, 2.6], [-0.4, -2.6], [2.0, 2.0]])


def make_replay_dataset(root: Path, seed: int = 0) -> Path:
    """The synthetic dataset of the module docstring, robot 1, in MRCLAM format."""
    rng = np.random.default_rng(seed)
    v, w = 0.3, 0.2
    t0 = 1_000.0
    t_odo = t0 + np.arange(0.0, 30.0, 0.1)
    t_gt = t0 - 0.5 + np.arange(0.0, 31.0, 0.05)
    start = np.array([1.5, 0.0, np.pi / 2])  # on the circle x^2 + y^2 = 1.5^2, counter-clockwise

    def pose_at(t: np.ndarray) -> np.ndarray:
        a = w * (t - t0)
        return np.column_stack([1.5 * np.cos(a), 1.5 * np.sin(a), wrap_angle(start[2] + a)])

    gt = pose_at(t_gt)
    odo_rows = [f"{t:.3f}\t{v:.4f}\t{w + 0.03:.4f}" for t in t_odo]
    gt_rows = [
        f"{t:.3f}\t{p[0]:.6f}\t{p[1]:.6f}\t{p[2]:.6f}" for t, p in zip(t_gt, gt, strict=True)
    ]
    meas: list[tuple[float, str]] = []
    for t in np.arange(t0 + 0.25, t0 + 29.9, 0.5):
        p = pose_at(np.array([t]))[0]
        for j, lm in enumerate(LANDMARKS):
            d = lm - p[:2]
            r = float(np.hypot(*d))
            if r > 4.0:
                continue
            b = float(wrap_angle(np.arctan2(d[1], d[0]) - p[2]))
            r += rng.normal(0.0, noise.RANGE_SIGMA)
            b += rng.normal(0.0, noise.BEARING_SIGMA)
            meas.append((t, f"{t:.3f}\t{BARCODES[5 + j]}\t{r:.5f}\t{b:.5f}"))
    meas.append((t0 + 1.0, f"{t0 + 1.0:.3f}\t{BARCODES[1]}\t2.0\t0.1"))  # robot 2: dropped
    meas.append((t0 + 1.5, f"{t0 + 1.5:.3f}\t99\t2.0\t0.1"))  # unknown barcode: dropped
    meas_rows = [line for _, line in sorted(meas, key=lambda m: m[0])]
    lm_rows = [f"{6 + j}\t{x:.6f}\t{y:.6f}\t0.001\t0.001" for j, (x, y) in enumerate(LANDMARKS)]
    return make_dataset(
        root, odometry=odo_rows, groundtruth=gt_rows, measurements=meas_rows, landmarks=lm_rows
    )


def _cli(args: list[str]) -> int:
    return grr_env.cli.main(args)


BASE = ["--runs", "2", "--bootstrap", "200", "--particles", "20", "--noise", "default"]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_replay_dataset(tmp_path_factory.mktemp("data") / "MRCLAM_Synthetic")


@pytest.fixture(scope="module")
def replayed(synthetic: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One CLI replay of the synthetic dataset with figures and TUM export."""
    out = tmp_path_factory.mktemp("replay")
    code = _cli(["replay", "--dataset", str(synthetic), "--robot", "1", "--out", str(out),
                 "--tum", *BASE])  # fmt: skip
    assert code == 0
    return out


def _config(dataset: Path, **kw: object) -> ReplayConfig:
    params: dict[str, object] = {
        "dataset": str(dataset),
        "runs": 2,
        "particles": 20,
        "noise": "default",
    }
    params.update(kw)
    return resolve_noise(ReplayConfig(**params))  # type: ignore[arg-type]


# --- the CLI on the synthetic dataset ------------------------------------------------------------


def test_replay_writes_summaries_figures_and_tum(replayed: Path) -> None:
    md = (replayed / "summary.md").read_text()
    assert "# Replay: MRCLAM_Synthetic, robot 1" in md
    assert "| pose RMS [m] |" in md and "dead reckoning" in md
    assert "Why GRR selects" in md
    assert "## Table III — fastslam2" in md  # the harness's tables follow
    csv_text = (replayed / "summary.csv").read_text().splitlines()
    assert csv_text[0].startswith("metric,filter,resampler,kind,mean")
    dr_rows = [ln for ln in csv_text if f",{DEAD_RECKONING}," in ln]
    assert {ln.split(",")[0] for ln in dr_rows} >= {"rms_pose_error", "final_feature_error"}
    assert any(
        ln.startswith("rms_pose_error,fastslam2,grr-rsr,paired_difference") for ln in csv_text
    )
    for name in ("path_rsr.png", "path_grr.png", "pose_error.png", "nees.png"):
        assert (replayed / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    tum = replayed / "tum"
    names = sorted(p.name for p in tum.iterdir())
    assert names == sorted(
        ["true.tum", "dead_reckoning.tum"]
        + [f"fastslam2_{r}_r{i:04d}.tum" for r in ("rsr", "grr") for i in range(2)]
    )
    t_true, p_true = read_tum(tum / "true.tum")
    t_est, p_est = read_tum(tum / "fastslam2_grr_r0001.tum")
    np.testing.assert_allclose(t_true, t_est)
    assert p_true.shape == p_est.shape and len(t_true) > 200


def test_second_invocation_skips_finished_runs(
    replayed: Path, synthetic: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    records = sorted((replayed / "runs").rglob("*.npz"))
    assert len(records) == 4
    stamps = [p.stat().st_mtime_ns for p in records]
    before = (replayed / "summary.csv").read_text()
    code = _cli(["replay", "--dataset", str(synthetic), "--robot", "1", "--out", str(replayed),
                 "--no-plots", *BASE])  # fmt: skip
    assert code == 0
    assert "4 runs (0 new)" in capsys.readouterr().out
    assert [p.stat().st_mtime_ns for p in records] == stamps
    assert (replayed / "summary.csv").read_text() == before
    # one more seed: only the new runs are computed
    res = replay_robot(_config(synthetic, runs=3), replayed, plots=False,
                       analysis=Analysis(n_boot=200))  # fmt: skip
    assert res.result.n_run_now == 2
    assert len(sorted((replayed / "runs").rglob("*.npz"))) == 6


def test_exported_tum_matches_the_summary_and_evo(replayed: Path, synthetic: Path) -> None:
    tum = replayed / "tum"
    _, true = read_tum(tum / "true.tum")
    _, est = read_tum(tum / "fastslam2_rsr_r0000.tum")
    cfg = _config(synthetic)
    trace = load_trace(cfg)
    _, seed0 = run_seeds(cfg.seed, 0)
    with registered_filter("fastslam2", cfg, trace) as (name, _):  # as the replay built it
        rec = replay(trace, cfg, name, "rsr", seed0)
    ours = run_rms(rec["pose_error"])
    assert run_rms(np.hypot(*(est[:, :2] - true[:, :2]).T)) == pytest.approx(ours, abs=1e-9)
    pytest.importorskip("evo")
    from evo.core import metrics, sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(tum / "true.tum"))
    traj = file_interface.read_tum_trajectory_file(str(tum / "fastslam2_rsr_r0000.tum"))
    ref, traj = sync.associate_trajectories(ref, traj, max_diff=1e-4)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, traj))
    assert ape.get_statistic(metrics.StatisticsType.rmse) == pytest.approx(ours, abs=1e-9)


def test_filters_beat_dead_reckoning_on_the_synthetic_data(synthetic: Path, tmp_path: Path) -> None:
    """The synthetic odometry's +0.03 rad/s bias turns the dead-reckoned circle; the filters,
    which see the landmarks, stay within a fraction of that error (3 seeds, each)."""
    res = replay_robot(_config(synthetic, runs=3), tmp_path, plots=False,
                       analysis=Analysis(n_boot=200))  # fmt: skip
    dr = res.dr_values["rms_pose_error"]
    assert dr > 0.3
    for res_name in ("rsr", "grr"):
        rms = res.per_run[("fastslam2", res_name)]["rms_pose_error"]
        assert np.all(rms < 0.5 * dr), (res_name, rms, dr)


def test_several_robots_write_a_combined_table(synthetic: Path, tmp_path: Path) -> None:
    data = tmp_path / "two"
    shutil.copytree(synthetic, data)
    for kind in ("Odometry", "Groundtruth", "Measurement"):
        shutil.copy(data / f"Robot1_{kind}.dat", data / f"Robot2_{kind}.dat")
    out = tmp_path / "out"
    code = _cli(["replay", "--dataset", str(data), "--robot", "1-2", "--out", str(out),
                 "--no-plots", "--t-end", "10", *BASE])  # fmt: skip
    assert code == 0
    assert (out / "robot1" / "summary.md").is_file() and (out / "robot2" / "summary.md").is_file()
    md = (out / "summary.md").read_text()
    assert "robots 1, 2" in md and "| all |" in md
    rows = (out / "summary.csv").read_text().splitlines()
    head = rows[0].split(",")
    assert head[:3] == ["robot", "filter", "metric"] and "grr-rsr_diff" in head
    pose = [r.split(",") for r in rows[1:] if ",rms_pose_error," in r]
    assert [r[0] for r in pose] == ["1", "2", "all"]
    # robot 2 is a copy of robot 1: identical numbers, and the pooled row pairs all 4 runs
    col = head.index("rsr_median")
    assert pose[0][col] == pose[1][col]
    assert pose[2][head.index("grr-rsr_pairs")] == "4"


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--dataset", "{missing}"], "no such dataset directory"),
        (["--robot", "7"], "robot must be one of 1-5 (MRCLAM has five robots), got 7"),
        (["--robot", "one"], "robot must be a number 1-5"),
        (["--robot", "2"], "robot 2: no Robot2_Odometry.dat"),
        (["--resamplers", "rsr,bogus"], "unknown resampler 'bogus'; valid:"),
        (["--filter", "kalman"], "unknown filter 'kalman'; valid:"),
        (["--runs", "0"], "expected an integer >= 1"),
        (["--noise", "guess"], "invalid choice: 'guess'"),
        (["--format", "csv"], "no odometry.csv"),
    ],
)
def test_bad_cli_input_exits_2_with_a_clear_message(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
    message: str,
) -> None:  # fmt: skip
    args = ["replay", "--dataset", str(synthetic), "--out", str(tmp_path / "o"), "--runs", "1"]
    args += [a.replace("{missing}", str(tmp_path / "nowhere")) for a in extra]
    with pytest.raises(SystemExit) as exc:
        _cli(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    if "resampler" in message:
        assert "rsr" in err and "grr" in err and "systematic" in err
    assert not (tmp_path / "o").exists()


def test_parse_robots() -> None:
    assert parse_robots("all") == (1, 2, 3, 4, 5)
    assert parse_robots("1-5") == (1, 2, 3, 4, 5)
    assert parse_robots(" 4 ") == (4,)
    assert parse_robots("1-2,5,2") == (1, 2, 5)
    for bad in ("0", "6", "2-7"):
        with pytest.raises(ValueError, match="robot must be one of 1-5"):
            parse_robots(bad)
    for bad in ("", "a", "3-1", "1-2-3"):
        with pytest.raises(ValueError, match="robot must be a number 1-5"):
            parse_robots(bad)


# --- pieces --------------------------------------------------------------------------------------


def test_configuration_hash_follows_the_data_not_the_path(synthetic: Path, tmp_path: Path) -> None:
    cfg = _config(synthetic)
    moved = tmp_path / "elsewhere"
    shutil.copytree(synthetic, moved)
    assert _config(moved).config_hash() == cfg.config_hash()  # content, not location
    assert _config(synthetic, downsample=2).config_hash() != cfg.config_hash()
    assert _config(synthetic, noise="vicon").config_hash() != cfg.config_hash()
    assert _config(synthetic, particles=21).config_hash() != cfg.config_hash()
    assert _config(synthetic, runs=5).config_hash() == cfg.config_hash()  # more runs: same store
    changed = tmp_path / "changed"
    shutil.copytree(synthetic, changed)
    lines = (changed / "Robot1_Measurement.dat").read_text().splitlines()
    lines[-1] = lines[-1].rsplit("\t", 1)[0] + "\t0.01234"
    (changed / "Robot1_Measurement.dat").write_text("\n".join(lines) + "\n")
    assert _config(changed).config_hash() != cfg.config_hash()
    with pytest.raises(ValueError, match="noise must be one of self, vicon, default"):
        _config(synthetic, noise="loud")
    with pytest.raises(ValueError, match="robot must be one of 1-5"):
        _config(synthetic, robot=6)


def test_estimated_noise_goes_into_the_trace(synthetic: Path) -> None:
    tr = load_trace(_config(synthetic, noise="vicon"))
    est = estimate_noise(synthetic, robot=1)
    np.testing.assert_allclose(
        tr.model["obs_cov"], np.diag([est["range_sigma"] ** 2, est["bearing_sigma"] ** 2])
    )
    np.testing.assert_allclose(
        tr.model["control_cov"], np.diag([est["v_psd"], est["omega_psd"]]) / np.median(tr.dt)
    )
    assert "Vicon fit" in tr.model["noise_source"] and tr.model["noise_oracle"]
    default = load_trace(_config(synthetic))
    np.testing.assert_allclose(default.model["obs_cov"], noise.DEFAULT_OBS_COV)
    assert trace_fingerprint(tr) != trace_fingerprint(default)


def test_final_pass_reproduces_the_record(synthetic: Path) -> None:
    cfg = _config(synthetic)
    trace = load_trace(cfg)
    _, seed = run_seeds(cfg.seed, 1)
    with registered_filter("fastslam2", cfg, trace) as (name, _):  # as the replay builds it
        rec = replay(trace, cfg, name, "grr", seed)
    extra = final_pass(trace, cfg, "fastslam2", "grr", seed)
    np.testing.assert_array_equal(extra["pass_pose_mean"], rec["pose_mean"])
    d = np.hypot(*(extra["final_landmark_means"][:6] - LANDMARKS).T)
    np.testing.assert_allclose(d, rec["final_feature_errors"][:6])
    assert np.isnan(rec["final_feature_errors"][6:]).all() and not extra["final_seen"][6:].any()
    # the GRR diagnostics agree with what GRR selected
    both = extra["diag_cells_both"]
    np.testing.assert_array_equal(both > 0, rec["grr_selected"] > 0)
    # steps without sightings of mapped landmarks have equal weights, and nobody above the mean
    none = ~extra["diag_has_obs"]
    assert none.any() and extra["diag_uniform"][none].all()
    assert (extra["diag_above_mean"][none] == 0).all()
    assert not extra["diag_uniform"][extra["diag_has_obs"]].any()


def _straight_trace() -> Trace:
    """10 steps of 1 s at 1 m/s along +x from the origin, exact controls; one landmark at
    (5, 2) sighted without noise after steps 2 and 7."""
    poses = np.zeros((11, 3))
    poses[:, 0] = np.arange(11.0)
    lm = np.array([[5.0, 2.0], [np.nan, np.nan]])
    obs, offsets = [], [0]
    for t in range(10):
        if t in (2, 7):
            d = lm[0] - poses[t + 1, :2]
            obs.append([0.0, np.hypot(*d), np.arctan2(d[1], d[0])])
        offsets.append(len(obs))
    q = np.diag([0.01, 0.001])
    return Trace(
        motion_model="unicycle",
        initial_pose=poses[0].copy(),
        controls=np.tile([1.0, 0.0], (10, 1)),
        dt=np.ones(10),
        obs=np.array(obs),
        obs_offsets=np.array(offsets, dtype=np.intp),
        n_landmarks=2,
        true_poses=poses,
        landmarks=lm,
        model={"control_cov": q.tolist(), "obs_cov": np.diag([0.01, 0.001]).tolist()},
    )


def test_dead_reckoning_record_by_hand() -> None:
    tr = _straight_trace()
    rec = dead_reckoning_record(tr)
    np.testing.assert_allclose(rec["pose_error"], 0.0, atol=1e-12)
    np.testing.assert_allclose(rec["feature_rms"][:2], np.nan)
    np.testing.assert_allclose(rec["feature_rms"][2:], 0.0, atol=1e-12)
    np.testing.assert_array_equal(rec["n_seen"], [0, 0, 1, 1, 1, 1, 1, 1, 1, 1])
    # one step of P' = Gu Q Gu^T from P = 0: var x = dt^2 q_v, var theta = dt^2 q_w,
    # var y = (v dt^2 / 2)^2 q_w
    np.testing.assert_allclose(np.diag(rec["pose_cov"][0]), [0.01, 0.25 * 0.001, 0.001])
    # the covariance grows, the error is zero, so the NEES is 0 where defined
    assert rec["pose_cov"][-1][1, 1] > rec["pose_cov"][0][1, 1]
    np.testing.assert_allclose(rec["nees"][np.isfinite(rec["nees"])], 0.0, atol=1e-9)
    # a biased odometry: the map follows the dead-reckoned pose
    biased = dataclasses.replace(tr, controls=np.tile([1.1, 0.0], (10, 1)))
    rec = dead_reckoning_record(biased)
    np.testing.assert_allclose(rec["pose_error"], 0.1 * np.arange(1, 11), atol=1e-12)
    # sighted from x = 3.3 (true 3) and x = 8.8 (true 8): estimates 5.3 then mean 5.55
    np.testing.assert_allclose(rec["final_landmark_means"][0], [5.55, 2.0], atol=1e-12)
    assert np.isnan(rec["final_feature_errors"][1])


def test_synthetic_trace_is_as_generated(synthetic: Path) -> None:
    tr = load_trace(_config(synthetic, assign="interval"))  # one step per odometry interval
    assert tr.meta["sightings_robot"] == 1 and tr.meta["sightings_unknown_barcode"] == 1
    assert len(tr) == 299
    assert tr.true_poses is not None
    # the odometry's heading bias: 0.03 rad/s over the run
    poses = np.empty((len(tr) + 1, 3))
    poses[0] = tr.initial_pose
    for i in range(len(tr)):
        poses[i + 1] = unicycle_step(poses[i], tr.controls[i], float(tr.dt[i]))
    drift = wrap_angle(poses[-1, 2] - tr.true_poses[-1, 2])
    assert float(drift) == pytest.approx(0.03 * tr.times[-1], abs=1e-6)


# --- Dataset 7 -----------------------------------------------------------------------------------


@pytest.mark.skipif(
    not (DATASET7 / "Robot1_Odometry.dat").is_file(),
    reason=f"MRCLAM Dataset 7 not found at {DATASET7}",
)
def test_dataset7_replay_far_below_dead_reckoning(tmp_path: Path) -> None:
    """Robot 1 of Dataset 7, the whole log (about 890 s) at ``downsample=10`` (5,860 steps of
    ~0.15 s), FastSLAM 2.0 + RSR, 50 particles, 3 filter seeds, default noise model: the median
    pose RMS over the seeds is below half of odometry-only dead reckoning's, and every seed
    is below dead reckoning's. No frame run (``frame_run=3``: no extra pass for figures).
    (About 15 s on one core.)"""
    cfg = ReplayConfig(dataset=str(DATASET7), robot=1, downsample=10, runs=3, frame_run=3,
                       resamplers=("rsr",), noise="default")  # fmt: skip
    res = replay_robot(cfg, tmp_path, plots=False, analysis=Analysis(n_boot=200))
    dr = res.dr_values["rms_pose_error"]
    rms = res.per_run[("fastslam2", "rsr")]["rms_pose_error"]
    assert 3.0 < dr < 6.0  # Dataset 7 robot 1: 4.09 m
    assert float(np.median(rms)) < 0.5 * dr, (rms, dr)
    assert np.all(rms < dr), (rms, dr)


# --- impossible rows, divergence, where the data are (issue 10, row 8) ---------------------------


def _edit_line(path: Path, lineno: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[lineno - 1] = text
    path.write_text("\n".join(lines) + "\n")


def _copy(synthetic: Path, tmp_path: Path) -> Path:
    data = tmp_path / "MRCLAM_Dataset7"
    shutil.copytree(synthetic, data)
    return data


def test_impossible_rows_are_rejected_with_file_and_line(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An absurd odometry row (1e300 m/s), a zero and a negative range, a range of 1e300 m and a
    ground-truth x of 1e6 m are each rejected, counted and listed with file:line; the replay
    still runs and stays as good as on the clean data (rows 5+ are data: 4 header lines)."""
    data = _copy(synthetic, tmp_path)
    odo = data / "Robot1_Odometry.dat"
    t21 = odo.read_text().splitlines()[20].split("\t")[0]
    _edit_line(odo, 21, f"{t21} \t 1e300 \t 0.000")
    meas = data / "Robot1_Measurement.dat"
    rows = meas.read_text().splitlines()
    for lineno, rng in ((10, "0.0"), (11, "-1.5"), (12, "1e300")):
        t, code, _, b = rows[lineno - 1].split("\t")
        _edit_line(meas, lineno, f"{t}\t{code}\t{rng}\t{b}")
    gt = data / "Robot1_Groundtruth.dat"
    t, _, y, th = gt.read_text().splitlines()[99].split("\t")
    _edit_line(gt, 100, f"{t}\t1e6\t{y}\t{th}")
    out = tmp_path / "out"
    code = _cli(["replay", "--dataset", str(data), "--out", str(out), "--no-plots", *BASE])
    assert code == 0
    err = capsys.readouterr().err
    assert "5 physically impossible rows rejected" in err and f"{odo}:21:" in err
    md = (out / "summary.md").read_text()
    for where in (f"{odo}:21:", f"{meas}:10:", f"{meas}:11:", f"{meas}:12:", f"{gt}:100:"):
        assert where in md, where
    assert "odometry_speed 1" in md and "sighting_range_not_positive 2" in md
    assert "sighting_range_too_far 1" in md and "groundtruth_outside_arena 1" in md
    tr = load_trace(_config(data))
    clean = load_trace(_config(synthetic))
    assert tr.meta["rejected_total"] == 5
    assert (np.abs(tr.controls) < 10).all() and (tr.obs[:, 1] > 0).all()
    assert tr.obs.shape[0] == clean.obs.shape[0] - 3
    assert tr.true_poses is not None and np.abs(tr.true_poses[:, :2]).max() < 10


def test_strict_limits_make_an_impossible_row_an_error(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _copy(synthetic, tmp_path)
    meas = data / "Robot1_Measurement.dat"
    t, code, _, b = meas.read_text().splitlines()[9].split("\t")
    _edit_line(meas, 10, f"{t}\t{code}\t-0.5\t{b}")
    with pytest.raises(SystemExit) as exc:
        _cli(["replay", "--dataset", str(data), "--out", str(tmp_path / "o"), "--strict", *BASE])
    assert exc.value.code == 2
    assert f"{meas}:10: range <= 0 m" in capsys.readouterr().err
    # a tighter configurable limit rejects what the default accepts
    odo = data / "Robot1_Odometry.dat"
    t30 = odo.read_text().splitlines()[29].split("\t")[0]
    _edit_line(odo, 30, f"{t30}\t5.0\t0.23")
    _edit_line(meas, 10, f"{t}\t{code}\t0.5\t{b}")
    assert load_trace(_config(data)).meta["rejected_total"] == 0
    tr = load_trace(_config(data, max_speed=1.0))
    assert tr.meta["rejected"]["odometry_speed"] == 1 and tr.meta["rejected_total"] == 1


def test_a_diverged_run_is_an_outcome_not_a_number(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With the speed limit lifted, the 1e300 row makes every run diverge: flagged on stderr and
    in summary.md/csv, no pose RMS shown for it, exit status 3."""
    data = _copy(synthetic, tmp_path)
    odo = data / "Robot1_Odometry.dat"
    t21 = odo.read_text().splitlines()[20].split("\t")[0]
    _edit_line(odo, 21, f"{t21} \t 1e300 \t 0.000")
    out = tmp_path / "out"
    code = _cli(["replay", "--dataset", str(data), "--out", str(out), "--no-plots",
                 "--max-speed", "1e301", *BASE])  # fmt: skip
    assert code == 3
    captured = capsys.readouterr()
    assert "fastslam2 + rsr DIVERGED in 2 of 2 runs" in captured.err
    assert "rsr diverged" in captured.out
    md = (out / "summary.md").read_text()
    assert "DIVERGED: 2 of 2 runs of fastslam2 + rsr" in md
    assert "| pose RMS [m] | – | – |" in md
    assert "| diverged runs (count) | 2 of 2 | 2 of 2 |" in md
    csv_rows = (out / "summary.csv").read_text().splitlines()
    assert "diverged_runs,fastslam2,rsr,count,2" in "\n".join(csv_rows)


def test_the_data_are_found_through_grr_slam_data_or_the_shared_folder(
    synthetic: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from grr_env.replay.mrclam import data_root, find_dataset

    shared = tmp_path / "shared" / "data" / "mrclam"
    shared.mkdir(parents=True)
    _copy(synthetic, shared)
    work = tmp_path / "project"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.delenv("GRR_SLAM_DATA", raising=False)
    assert data_root() == Path("../shared/data/mrclam")
    assert (find_dataset() / "Robot1_Odometry.dat").is_file()
    args = ["replay", "--out", str(tmp_path / "o1"), "--no-plots", "--t-end", "5", *BASE]
    assert _cli(args) == 0
    elsewhere = tmp_path / "elsewhere"
    _copy(synthetic, elsewhere)
    shutil.rmtree(shared)
    monkeypatch.setenv("GRR_SLAM_DATA", str(elsewhere))
    assert find_dataset() == elsewhere / "MRCLAM_Dataset7"
    args = ["replay", "--out", str(tmp_path / "o2"), "--no-plots", "--t-end", "5", *BASE]
    assert _cli(args) == 0
    assert "MRCLAM_Dataset7" in (tmp_path / "o2" / "summary.md").read_text()


def test_resample_threshold_flag_reaches_the_filter_and_the_report(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--resample-threshold F`` resamples only when ESS < F N; the summary says which."""
    out = {}
    for name, extra in (("every", []), ("ess", ["--resample-threshold", "0.5"])):
        d = tmp_path / name
        args = ["replay", "--dataset", str(synthetic), "--out", str(d), "--runs", "1",
                "--resamplers", "rsr", "--no-plots", "--noise", "vicon", *extra]  # fmt: skip
        assert _cli(args) == 0
        (npz,) = sorted(d.glob("runs/*/*.npz"))
        out[name] = (np.load(npz)["resampled"], (d / "summary.md").read_text())
    every, ess = out["every"], out["ess"]
    assert every[0].all()  # the default resamples at every step
    assert 0 < ess[0].sum() < every[0].sum()  # ESS-triggered: at some steps, not all
    assert "resampling every step" in every[1]
    assert "resampling when ESS < 0.5 N" in ess[1]
    for bad in ("0", "1.5", "nan"):
        with pytest.raises(SystemExit):
            _cli(["replay", "--dataset", str(synthetic), "--resample-threshold", bad])
        assert "--resample-threshold" in capsys.readouterr().err
