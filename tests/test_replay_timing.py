"""Sightings fused at their own time (``assign="exact"``) and the per-step control covariance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import filters
from grr_env.replay.log import EXACT_TOLERANCE
from grr_env.replay.mrclam import load_mrclam
from grr_env.replay.robust import RobustFilter
from tests.test_mrclam import make_dataset


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    return make_dataset(tmp_path / "MRCLAM_Synthetic")


def test_exact_cuts_each_step_at_its_sighting_times(dataset: Path) -> None:
    # odometry rows at 10.0, 10.1, 10.3, 10.4, 10.6; kept sightings at 10.04, 10.1, 10.25, 10.39
    # and 10.6 (10.1 and 10.6 are step ends already, so three cuts)
    tr = load_mrclam(dataset, robot=1, assign="exact")
    ends = tr.meta["start_time"] + np.cumsum(tr.dt)
    np.testing.assert_allclose(ends, [10.04, 10.1, 10.25, 10.3, 10.39, 10.4, 10.6], atol=1e-9)
    np.testing.assert_allclose(
        tr.controls,
        [[0.5, 0.1], [0.5, 0.1], [1.0, 0.2], [1.0, 0.2], [1.5, -0.3], [1.5, -0.3], [2.0, 0.0]],
        atol=1e-9,
    )
    np.testing.assert_array_equal(tr.obs_offsets, [0, 1, 2, 3, 3, 4, 4, 5])
    np.testing.assert_array_equal(tr.obs[:, 0], [1, 2, 14, 13, 0])
    assert tr.meta["sighting_cuts"] == 3
    assert tr.meta["obs_lag_max"] == pytest.approx(0.0, abs=1e-9)
    # the interval assignment of the same log fuses them up to 0.06 s late
    assert load_mrclam(dataset, robot=1, assign="interval").meta["obs_lag_max"] == pytest.approx(
        0.06
    )


def test_exact_pieces_take_the_logged_commands_not_the_merged_average(dataset: Path) -> None:
    """With two odometry intervals merged per step, a cut step's pieces get the zero-order-hold
    commands over each piece, and every merged step keeps its distance and turn."""
    merged = load_mrclam(dataset, robot=1, downsample=2, assign="interval")
    tr = load_mrclam(dataset, robot=1, downsample=2, assign="exact")
    ends = tr.meta["start_time"] + np.cumsum(tr.dt)
    np.testing.assert_allclose(ends, [10.04, 10.1, 10.25, 10.3, 10.39, 10.6], atol=1e-9)
    np.testing.assert_allclose(
        tr.controls[:, 0], [0.5, 0.5, 1.0, 1.0, 1.5, (1.5 * 0.01 + 2.0 * 0.2) / 0.21], atol=1e-9
    )
    moved = tr.controls * tr.dt[:, None]
    np.testing.assert_allclose(moved[:4].sum(0), merged.controls[0] * merged.dt[0], atol=1e-12)
    np.testing.assert_allclose(moved[4:].sum(0), merged.controls[1] * merged.dt[1], atol=1e-12)
    assert tr.true_poses is not None and tr.true_poses.shape == (len(tr) + 1, 3)


def test_exact_does_not_cut_within_the_tolerance_of_a_step_end(tmp_path: Path) -> None:
    near = 10.1 + 0.5 * EXACT_TOLERANCE
    root = make_dataset(
        tmp_path / "MRCLAM_Near",
        measurements=[f"{near:.9f}\t 81 \t 2.0 \t 0.1", "10.200000000\t 7 \t 3.0 \t 0.2"],
    )
    tr = load_mrclam(root, robot=1, assign="exact")
    assert tr.meta["sighting_cuts"] == 1  # only 10.2
    np.testing.assert_allclose(np.cumsum(tr.dt)[:3], [0.1, 0.2, 0.3], atol=1e-9)
    # 10.1 + 5e-7 s is fused at the end of step 0 (10.1), not 0.1 s late at 10.2
    np.testing.assert_array_equal(tr.obs_offsets[:3], [0, 1, 2])
    np.testing.assert_array_equal(tr.obs[:2, 0], [1, 2])


def test_assignment_names_are_checked(dataset: Path) -> None:
    with pytest.raises(ValueError, match="assign must be one of exact, interval, nearest"):
        load_mrclam(dataset, assign="closest")


# --- the per-step control covariance ------------------------------------------------------------


def _fs(name: str, q: np.ndarray, seed: int = 3) -> filters.FastSLAMBase:
    return filters.make(name, resampler="rsr", n_particles=20, seed=seed, n_landmarks=2,
                        control_cov=q, obs_cov=np.diag([0.01, 0.001]))  # fmt: skip


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
def test_assigned_control_cov_acts_like_a_constructed_one(name: str) -> None:
    """A filter whose Q is assigned after construction steps bit for bit like one built with it
    (FastSLAM 1.0 samples with a cached Cholesky factor, which must follow)."""
    q = np.diag([0.04, 0.09])
    built = _fs(name, q)
    assigned = _fs(name, np.diag([1e-6, 1e-6]))
    assigned.control_cov = q
    obs = np.array([[0.0, 2.0, 0.3], [1.0, 3.0, -0.4]])
    for f in (built, assigned):
        f.reset(np.zeros(3))
        for t in range(5):
            f.step([1.0, 0.2], obs if t % 2 else np.zeros((0, 3)), 0.1)
    np.testing.assert_array_equal(built.belief().particle_poses, assigned.belief().particle_poses)


def test_control_cov_assignment_is_validated() -> None:
    f = _fs("fastslam2", np.eye(2) * 0.01)
    with pytest.raises(ValueError, match="control_cov must be finite"):
        f.control_cov = np.array([[np.nan, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="control_cov must have shape"):
        f.control_cov = np.eye(3)
    with pytest.raises(ValueError, match="control_cov must be positive semi-definite"):
        f.control_cov = np.diag([-1e-3, 1.0])
    with pytest.raises(ValueError, match="control_cov must be finite"):
        f.control_cov = np.diag([np.inf, 1.0])
    np.testing.assert_array_equal(f.control_cov, np.eye(2) * 0.01)  # unchanged
    with pytest.raises(ValueError, match="read-only"):
        f.control_cov[0, 0] = 5.0  # a view: Q and its Cholesky factor cannot drift apart
    # a correlated Q and a non-float64 one take the general check, and are kept
    f.control_cov = [[0.04, 0.01], [0.01, 0.09]]
    np.testing.assert_array_equal(f.control_cov, [[0.04, 0.01], [0.01, 0.09]])
    f.control_cov = np.diag([0.5, 0.25]).astype(np.float32)
    np.testing.assert_array_equal(f.control_cov, np.diag([0.5, 0.25]))


def test_robust_filter_sets_q_from_the_densities_for_each_step() -> None:
    inner = _fs("fastslam2", np.eye(2))
    f = RobustFilter(inner, control_psd=(0.02, 0.005))
    f.reset(np.zeros(3))
    for dt in (0.1, 0.004, 1.5):
        f.step([0.5, 0.1], np.zeros((0, 3)), dt)
        np.testing.assert_allclose(inner.control_cov, np.diag([0.02, 0.005]) / dt, rtol=1e-15)
    with pytest.raises(ValueError, match="dt must be a positive number"):
        f.step([0.5, 0.1], np.zeros((0, 3)), 0.0)
    for bad in ((0.1,), (0.1, np.nan), (-1.0, 0.1)):
        with pytest.raises(ValueError, match="control_psd must be two finite non-negative"):
            RobustFilter(inner, control_psd=bad)  # type: ignore[arg-type]


# --- cuts in timing gaps, close sightings (found in review) -------------------------------------


def _gap_log(tmp_path: Path, sightings: str) -> Path:
    """Odometry at 0, .1, .2, .3, 2.0, 2.1, 2.2 s (a 1.7-s gap); only the row at 0.2 s moves
    (1 m/s, 0.5 rad/s), so the log drives 0.1 m and turns 0.05 rad in all."""
    from tests.test_replay_csv import _small

    odo = "t,v,omega\n0,0,0\n0.1,0,0\n0.2,1,0.5\n0.3,0,0\n2.0,0,0\n2.1,0,0\n2.2,0,0\n"
    return _small(tmp_path / "log", **{
        "odometry.csv": odo, "observations.csv": sightings,
        "groundtruth.csv": "-1,0,0,0\n3,0,0,0\n",
    })  # fmt: skip


@pytest.mark.parametrize("downsample", [1, 2, 3])
@pytest.mark.parametrize(
    "sightings", ["t,id,range,bearing\n", "0.25,0,2,0\n", "0.25,0,2,0\n1.3,2,3,0\n2.15,0,2,0\n"]
)
def test_exact_keeps_the_logged_motion_with_gaps_and_merged_steps(
    tmp_path: Path, downsample: int, sightings: str
) -> None:
    from grr_env.replay.csv import read_csv_log
    from grr_env.replay.log import clean_log, log_to_trace

    log = clean_log(read_csv_log(_gap_log(tmp_path, sightings)))
    tr = log_to_trace(log, downsample=downsample)
    moved = (tr.controls * tr.dt[:, None]).sum(axis=0)
    np.testing.assert_allclose(moved, [0.1, 0.05], atol=1e-12)
    assert (tr.dt > 0).all()
    assert tr.meta["timing_gaps"] >= (1 if downsample < 3 else 0)  # (3: two steps, no median)
    # every piece carries the motion logged over it: nothing moves outside [0.2, 0.3] s
    starts = tr.meta["start_time"] + np.concatenate([[0.0], np.cumsum(tr.dt)[:-1]])
    ends = starts + tr.dt
    outside = (ends <= 0.2 + 1e-12) | (starts >= 0.3 - 1e-12)
    np.testing.assert_allclose(tr.controls[outside], 0.0, atol=1e-12)
    # and each sighting is fused at the end of a step, at its own time
    fused_at = ends[np.repeat(np.arange(len(tr)), np.diff(tr.obs_offsets))]
    t_kept = np.sort(log.sightings.rows[:, 0])
    np.testing.assert_allclose(fused_at, t_kept[t_kept > starts[0]], atol=1e-9)


def test_exact_merges_sightings_closer_than_the_tolerance(tmp_path: Path) -> None:
    from grr_env.replay.csv import read_csv_log
    from grr_env.replay.log import clean_log, log_to_trace

    close = f"0.25,0,2,0\n{0.25 + 0.4 * EXACT_TOLERANCE:.10f},2,3,0\n"
    tr = log_to_trace(clean_log(read_csv_log(_gap_log(tmp_path, close))))
    assert tr.meta["sighting_cuts"] == 1
    assert tr.dt.min() > EXACT_TOLERANCE
    assert tr.obs.shape[0] == 2 and np.diff(tr.obs_offsets).max() == 2  # one step, both fused


def test_exact_fuses_every_sighting_within_the_tolerance(tmp_path: Path) -> None:
    """Two sightings just after a bound, 0.5 and 1.4 tolerances from it: the first is fused at
    the bound, the second gets a cut of its own (merging first dropped both cuts)."""
    from grr_env.replay.csv import read_csv_log
    from grr_env.replay.log import clean_log, log_to_trace

    t1, t2 = 0.1 + 0.5 * EXACT_TOLERANCE, 0.1 + 1.4 * EXACT_TOLERANCE
    log = clean_log(read_csv_log(_gap_log(tmp_path, f"{t1:.10f},0,2,0\n{t2:.10f},2,3,0\n")))
    tr = log_to_trace(log)
    assert tr.meta["sighting_cuts"] == 1
    assert tr.meta["obs_lag_max"] <= EXACT_TOLERANCE


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")  # np.matrix
def test_control_cov_takes_array_subclasses_through_the_general_check() -> None:
    f = _fs("fastslam1", np.eye(2) * 0.01)
    f.control_cov = np.matrix(np.diag([1.0, 2.0]))
    assert type(f.control_cov) is np.ndarray
    np.testing.assert_array_equal(f.control_cov, np.diag([1.0, 2.0]))
