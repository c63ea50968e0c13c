"""Unknown data association in grr_env: a sensor without identities, clutter and missed
detections, the Trace's true ids, the association metrics and ``compare --association ml``."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from grr_env import metrics
from grr_env.cli import main as cli_main
from grr_env.sensor import hide_identities, observe, visible
from grr_env.simulate import SimConfig, simulate
from grr_env.study.aggregate import summarize
from grr_env.study.config import StudyConfig, run_seeds
from grr_env.study.runner import TIMING_KEYS, replay, simulate_trace
from grr_env.trace import Trace
from grr_env.world import load_world

WORLD = load_world("paper")


def _pose_seeing_many() -> np.ndarray:
    """A pose of the paper world's start with the most landmarks in view."""
    return np.asarray(WORLD.start_pose("lap"), dtype=np.float64)


# --------------------------------------------------------------------------- sensor
def test_defaults_draw_exactly_what_the_plain_sensor_draws() -> None:
    """With p_detect = 1 and no clutter the sensor consumes the same random numbers as a
    parameter object without those fields: identical rows, identical generator state after."""
    cfg = SimConfig()
    plain = SimpleNamespace(**{k: getattr(cfg, k) for k in
                               ("max_range", "min_range", "fov", "sigma_r", "sigma_b")})
    pose = _pose_seeing_many()
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(5):
        np.testing.assert_array_equal(observe(pose, WORLD, cfg, a), observe(pose, WORLD, plain, b))
    assert a.bit_generator.state == b.bit_generator.state


def test_missed_detections_follow_p_detect() -> None:
    """Fraction detected over 600 scans of the visible landmarks: p_detect = 0.7 within 4
    binomial standard deviations; detected rows are a subset of the visible ids, still sorted."""
    cfg = SimConfig(p_detect=0.7)
    pose = _pose_seeing_many()
    vis = np.flatnonzero(visible(pose, WORLD, cfg))
    assert vis.size >= 3
    rng = np.random.default_rng(0)
    n_scans, detected = 600, 0
    for _ in range(n_scans):
        rows = observe(pose, WORLD, cfg, rng)
        ids = rows[:, 0].astype(int)
        assert np.all(np.isin(ids, vis)) and np.all(np.diff(ids) > 0)
        detected += ids.size
    trials = n_scans * vis.size
    sd = math.sqrt(trials * 0.7 * 0.3)
    assert abs(detected - 0.7 * trials) < 4 * sd, (detected, trials)


def test_clutter_is_poisson_and_uniform_over_the_footprint() -> None:
    """Poisson(3) false detections per scan (mean within 4 standard errors over 800 scans),
    id -1, after the real rows, inside the footprint, uniform over its area: E[r^2] is the
    mean of min_range^2 and max_range^2, the bearing mean is 0 (each within 4 standard errors)."""
    cfg = SimConfig(report_ids=False, clutter_rate=3.0)
    pose = _pose_seeing_many()
    n_real = int(np.count_nonzero(visible(pose, WORLD, cfg)))
    rng = np.random.default_rng(1)
    counts, r, b = [], [], []
    for _ in range(800):
        rows = observe(pose, WORLD, cfg, rng)
        assert np.all(rows[:n_real, 0] >= 0) and np.all(rows[n_real:, 0] == -1)
        fake = rows[n_real:]
        counts.append(fake.shape[0])
        r.append(fake[:, 1])
        b.append(fake[:, 2])
    counts_a = np.asarray(counts)
    assert abs(counts_a.mean() - 3.0) < 4 * math.sqrt(3.0 / counts_a.size)
    rr, bb = np.concatenate(r), np.concatenate(b)
    assert rr.min() >= cfg.min_range and rr.max() <= cfg.max_range
    assert np.abs(bb).max() <= cfg.fov / 2 + 1e-12
    lo2, hi2 = cfg.min_range**2, cfg.max_range**2
    se_r2 = (hi2 - lo2) / math.sqrt(12 * rr.size)
    assert abs(np.mean(rr**2) - (lo2 + hi2) / 2) < 4 * se_r2
    assert abs(bb.mean()) < 4 * (cfg.fov / math.sqrt(12)) / math.sqrt(bb.size)


def test_hide_identities_sorts_by_bearing_and_keeps_the_truth() -> None:
    rows = np.array([[3, 2.0, 0.5], [7, 3.0, -0.2], [-1, 4.0, 0.1], [9, 1.5, -1.0]])
    hidden, ids = hide_identities(rows)
    np.testing.assert_array_equal(ids, [9, 7, -1, 3])
    np.testing.assert_array_equal(hidden[:, 0], -1)
    np.testing.assert_array_equal(hidden[:, 1:], rows[[3, 1, 2, 0], 1:])
    empty, no_ids = hide_identities(np.zeros((0, 3)))
    assert empty.shape == (0, 3) and no_ids.shape == (0,)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"p_detect": 0.0}, r"p_detect: expected a probability in \(0, 1\]"),
        ({"p_detect": 1.5}, "p_detect"),
        ({"clutter_rate": -1.0, "report_ids": False}, "clutter_rate: expected a finite number"),
        ({"clutter_rate": float("inf"), "report_ids": False}, "clutter_rate"),
        ({"clutter_rate": 1.0}, "false detections have no landmark id; set report_ids=False"),
        ({"report_ids": "no"}, "report_ids: expected a bool"),
    ],
)
def test_bad_sensor_settings_are_rejected(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        SimConfig(**kwargs)


# --------------------------------------------------------------------------- trace
def test_trace_without_ids_carries_the_truth_separately(tmp_path: Path) -> None:
    """Hiding identities changes nothing else: the same seed gives the same measurements, in
    bearing order per step, ids -1 in the rows and the true ids in ``true_ids``; saved and
    loaded intact."""
    cfg = SimConfig(max_steps=None)
    known = simulate(WORLD, "lap", seed=4, config=cfg)
    hidden = simulate(WORLD, "lap", seed=4, config=dataclasses.replace(cfg, report_ids=False))
    assert known.ids_reported and not hidden.ids_reported
    np.testing.assert_array_equal(known.obs_offsets, hidden.obs_offsets)
    np.testing.assert_array_equal(known.controls, hidden.controls)
    np.testing.assert_array_equal(hidden.obs[:, 0], -1)
    assert hidden.true_ids is not None and hidden.true_ids.shape == (hidden.obs.shape[0],)
    for t in range(len(known)):
        k, h = known.observations(t), hidden.observations(t)
        tid = hidden.truth_ids()[hidden.obs_offsets[t] : hidden.obs_offsets[t + 1]]
        assert np.all(np.diff(h[:, 2]) >= 0)
        np.testing.assert_array_equal(np.column_stack([tid, h[:, 1:]]), k[np.argsort(k[:, 2])])
    np.testing.assert_array_equal(known.truth_ids(), known.obs[:, 0])
    assert hidden.model["report_ids"] is False and "report_ids" not in known.model
    path = tmp_path / "hidden.npz"
    hidden.save(path)
    back = Trace.load(path)
    np.testing.assert_array_equal(back.true_ids, hidden.true_ids)
    np.testing.assert_array_equal(back.obs, hidden.obs)


def test_trace_validates_true_ids() -> None:
    tr = simulate(WORLD, "lap", seed=0, config=SimConfig(report_ids=False))
    fields = {f.name: getattr(tr, f.name) for f in dataclasses.fields(Trace)}
    assert tr.obs.shape[0] > 2
    with pytest.raises(ValueError, match=r"true_ids: expected shape"):
        Trace(**{**fields, "true_ids": tr.true_ids[:-1]})
    bad = tr.true_ids.copy()
    bad[0] = tr.n_landmarks
    with pytest.raises(ValueError, match=r"true_ids: expected integer ids in \[-1, 50\)"):
        Trace(**{**fields, "true_ids": bad})
    obs = tr.obs.copy()
    obs[0, 0] = 3
    with pytest.raises(ValueError, match="column 0 must be -1 throughout"):
        Trace(**{**fields, "obs": obs})
    with pytest.raises(ValueError, match="landmark ids must be in"):
        Trace(**{**fields, "true_ids": None})


# --------------------------------------------------------------------------- metrics
def test_labelled_landmark_means_use_the_oldest_landmark_of_each_label() -> None:
    means = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]])
    out, seen = metrics.labelled_landmark_means(means, [2, -1, 0, 2], 4)
    np.testing.assert_array_equal(seen, [True, False, True, False])
    np.testing.assert_array_equal(out[0], [3.0, 3.0])
    np.testing.assert_array_equal(out[2], [1.0, 1.0])
    assert np.isnan(out[[1, 3]]).all()
    truth = np.array([[3.0, 4.0], [0, 0], [1.0, 1.0], [0, 0]])
    assert metrics.feature_rms(out, truth, seen) == pytest.approx(math.sqrt(0.5))
    with pytest.raises(ValueError, match=r"labels must lie in \[-1, 4\)"):
        metrics.labelled_landmark_means(means, [0, 1, 2, 4], 4)
    with pytest.raises(ValueError, match=r"labels must be \(4,\)"):
        metrics.labelled_landmark_means(means, [0, 1], 4)


# --------------------------------------------------------------------------- study
def test_study_config_association_and_hashes() -> None:
    known = StudyConfig()
    key = known.key_dict()
    assert "association" not in key
    assert not {"report_ids", "p_detect", "clutter_rate"} & set(key["sim"])
    ml = StudyConfig(association="ml")
    assert ml.config_hash() != known.config_hash()
    assert ml.sim_config().report_ids is False and ml.key_dict()["sim"]["report_ids"] is False
    pruned = StudyConfig(association="ml", association_params={"prune": True})
    assert pruned.config_hash() != ml.config_hash()
    params = pruned.filter_association_params()
    sim = pruned.sim_config()
    assert params == {"prune": True, "max_range": sim.max_range, "min_range": sim.min_range,
                      "fov": sim.fov}
    clutter = StudyConfig(association="ml", sim={"clutter_rate": 0.5})
    assert clutter.config_hash() != ml.config_hash()
    with pytest.raises(ValueError, match="association: unknown 'nn'; valid: known, ml"):
        StudyConfig(association="nn")
    with pytest.raises(ValueError, match="association_params only apply"):
        StudyConfig(association_params={"gate": 9.0})
    with pytest.raises(ValueError, match="report_ids=True contradicts"):
        StudyConfig(association="ml", sim={"report_ids": True}).sim_config()
    with pytest.raises(ValueError, match="'gate'"):
        StudyConfig(association="ml", association_params={"gate": -1.0}).validate_names()


@pytest.fixture(scope="module")
def ml_runs() -> tuple[StudyConfig, dict[str, dict]]:
    """The first 400 steps of the paper lap, ML association, clutter 0.5 per scan, 10 % missed
    detections, pruning; RSR and GRR on the same trace."""
    cfg = StudyConfig(
        association="ml", association_params={"prune": True}, runs=1, particles=30,
        max_steps=400, sim={"clutter_rate": 0.5, "p_detect": 0.9},
    )
    trace = simulate_trace(cfg, 0)
    _, fseed = run_seeds(cfg.seed, 0)
    return cfg, {r: replay(trace, cfg, "fastslam2", r, fseed) for r in ("rsr", "grr")}


def test_ml_replay_records_association_metrics(ml_runs) -> None:
    """Measured when written (30 particles, 400 steps, 17 landmarks observed): association
    accuracy 99.43 % (RSR) / 99.38 % (GRR) of pairs, 99.998 % weighted; 0.28 % of false
    detections fused with a true landmark; final map 19 landmarks: 3 spurious, 1 missed (pruned
    while occluded or undetected). Asserted: accuracy >= 0.95 (pairs and weighted),
    spurious <= 25, missed <= 2, feature RMS finite and the map within the world's landmark
    count by label."""
    _, recs = ml_runs
    for rec in recs.values():
        t = rec["pose_error"].shape[0]
        assert t == 400
        for key in ("assoc_accuracy", "map_size", "map_spurious", "map_missed"):
            assert rec[key].shape == (t,), key
        assert 0.95 <= float(rec["assoc_accuracy_total"]) <= 1.0
        assert 0.95 <= float(rec["assoc_weighted_accuracy"]) <= 1.0
        assert 0.0 <= float(rec["clutter_association_rate"]) <= 0.05
        assert rec["map_spurious"][-1] <= 25 and rec["map_missed"][-1] <= 2
        assert np.all(rec["map_size"] == rec["n_seen"] + rec["map_spurious"])
        assert np.isfinite(rec["feature_rms"][-1]) and rec["n_seen"][-1] <= 50
        assert np.count_nonzero(np.isfinite(rec["final_feature_errors"])) == rec["n_seen"][-1]


def test_ml_replay_is_deterministic(ml_runs) -> None:
    cfg, recs = ml_runs
    trace = simulate_trace(cfg, 0)
    _, fseed = run_seeds(cfg.seed, 0)
    again = replay(trace, cfg, "fastslam2", "grr", fseed)
    for key, val in recs["grr"].items():
        if key not in TIMING_KEYS:
            np.testing.assert_array_equal(again[key], val, err_msg=key)


def test_summary_reports_association_rows_with_paired_differences(ml_runs) -> None:
    cfg, recs = ml_runs
    records = {("fastslam2", r): [rec] for r, rec in recs.items()}
    rows = summarize(dataclasses.replace(cfg, runs=1), records)
    names = {(r.metric, r.resampler, r.kind) for r in rows}
    for m in ("association_accuracy", "final_map_spurious", "final_map_missed"):
        assert (m, "rsr", "value") in names and (m, "grr-rsr", "paired_difference") in names
    known_rows = summarize(dataclasses.replace(cfg, association="known",
                                               association_params={}), records)
    assert not any(r.metric == "association_accuracy" for r in known_rows)


def test_compare_cli_runs_the_study_under_unknown_association(tmp_path: Path) -> None:
    out = tmp_path / "ml"
    code = cli_main([
        "compare", "--association", "ml", "--clutter-rate", "0.5", "--prune", "--runs", "1",
        "--max-steps", "60", "--particles", "10", "--workers", "1", "--no-plots",
        "--bootstrap", "100", "--out", str(out),
    ])
    assert code == 0
    md = (out / "summary.md").read_text()
    assert "Unknown data association" in md and "association accuracy" in md
    csv = (out / "summary.csv").read_text()
    assert "association_accuracy,fastslam2,grr-rsr,paired_difference" in csv


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--clutter-rate", "1"], "--clutter-rate needs --association ml"),
        (["--prune"], "--prune applies to --association ml"),
        (["--association", "ml", "--clutter-rate", "-1"], "--clutter-rate must be a finite"),
        (["--association", "nn"], "invalid choice: 'nn'"),
    ],
)
def test_compare_cli_rejects_bad_association_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli_main(["compare", "--out", str(tmp_path), "--runs", "1", "--max-steps", "5", *extra])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
