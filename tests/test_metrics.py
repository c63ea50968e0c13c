"""Metric definitions against hand-computed cases (grr_env.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from grr_env import metrics as m


def test_position_errors_and_run_rms() -> None:
    est = np.array([[0.0, 0.0, 1.0], [3.0, 4.0, -2.0]])
    true = np.array([[3.0, 4.0, 0.0], [3.0, 0.0, 0.0]])
    e = m.position_errors(est, true)  # heading ignored
    np.testing.assert_allclose(e, [5.0, 4.0])
    assert m.run_rms(np.array([3.0, 4.0])) == pytest.approx(math.sqrt(12.5))
    assert m.run_rms(np.array([3.0, np.nan, 4.0])) == pytest.approx(math.sqrt(12.5))
    assert math.isnan(m.run_rms(np.array([np.nan])))
    with pytest.raises(ValueError, match="shape"):
        m.run_rms(np.zeros((2, 2)))


def test_table_and_figure_readings() -> None:
    mean, std = m.table_rms(np.array([1.0, 2.0, 3.0]))
    assert (mean, std) == pytest.approx((2.0, 1.0))  # sample std, ddof=1
    mu, sd = m.across_runs(np.array([[1.0, 2.0], [3.0, 4.0]]))
    np.testing.assert_allclose(mu, [2.0, 3.0])
    np.testing.assert_allclose(sd, [1.0, 1.0])  # population std over runs
    mu, sd = m.across_runs(np.array([[1.0, np.nan], [3.0, np.nan]]))
    assert np.isnan(mu[1]) and np.isnan(sd[1])


def test_feature_errors_only_seen_landmarks() -> None:
    means = np.array([[0.0, 0.0], [1.0, 1.0], [np.nan, np.nan], [9.0, 9.0]])
    truth = np.array([[0.0, 1.0], [1.0, 1.0], [5.0, 5.0], [np.nan, np.nan]])
    seen = np.array([True, True, False, True])  # last: truth unknown -> excluded
    d = m.feature_errors(means, truth, seen)
    np.testing.assert_allclose(d[:2], [1.0, 0.0])
    assert np.isnan(d[2]) and np.isnan(d[3])
    assert m.feature_rms(means, truth, seen) == pytest.approx(math.sqrt(0.5))
    assert math.isnan(m.feature_rms(means, truth, np.zeros(4, dtype=bool)))


def test_pose_nees_hand_cases() -> None:
    cov = np.diag([1.0, 4.0, 0.01])
    assert m.pose_nees(np.zeros(3), cov, np.array([1.0, 2.0, 0.1])) == pytest.approx(3.0)
    # heading difference across the ±pi seam is wrapped: 0.1 rad, not 2 pi - 0.1
    est = np.array([0.0, 0.0, math.pi - 0.05])
    true = np.array([0.0, 0.0, -math.pi + 0.05])
    assert m.pose_nees(est, cov, true) == pytest.approx(1.0)
    # correlated xy: inv([[2,1],[1,2]]) = [[2,-1],[-1,2]]/3, d = (1,1) -> 2/3
    c = np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])
    assert m.pose_nees(np.zeros(3), c, np.array([1.0, 1.0, 0.0])) == pytest.approx(2.0 / 3.0)
    # batched, and a singular covariance gives NaN instead of inf
    out = m.pose_nees(np.zeros((2, 3)), np.stack([cov, np.zeros((3, 3))]), np.ones((2, 3)))
    assert out.shape == (2,)
    assert out[0] == pytest.approx(1.0 + 0.25 + 100.0)
    assert np.isnan(out[1])


def test_nees_band_and_average() -> None:
    lo, hi = m.nees_band(50, dof=3)
    assert (round(lo, 2), round(hi, 2)) == (2.36, 3.72)  # DESIGN.md's band
    lo1, hi1 = m.nees_band(1)
    assert lo1 == pytest.approx(0.2158, abs=1e-4) and hi1 == pytest.approx(9.3484, abs=1e-4)
    avg, n = m.average_nees(np.array([[1.0, np.nan], [3.0, 5.0]]))
    np.testing.assert_allclose(avg, [2.0, 5.0])
    np.testing.assert_array_equal(n, [2, 1])
    assert m.fraction_in_band(np.array([1.0, 3.0, 3.5, np.nan, 9.0]), (2.36, 3.72)) == 0.5


def test_ess_and_copies() -> None:
    assert m.ess(np.array([0.5, 0.5])) == pytest.approx(2.0)
    assert m.ess(np.array([1.0, 1.0, 2.0])) == pytest.approx(1.0 / 0.375)  # normalised first
    np.testing.assert_array_equal(m.copies(np.array([0, 0, 2, 2, 2])), [2, 0, 3, 0, 0])
    assert m.distinct_count(np.array([0, 0, 2, 2, 2])) == 2
    with pytest.raises(ValueError):
        m.copies(np.array([0, 5]))


def test_ancestry_composition() -> None:
    anc = np.array(
        [
            [0, 1, 2, 3],  # t0: no resampling
            [0, 0, 2, 3],  # t1: particle 1 dropped
            [0, 1, 1, 1],  # t2: parents 0, 1 of the t1 set -> both descend from t0's 0
        ]
    )
    np.testing.assert_array_equal(m.unique_ancestors(anc, 1), [4, 3, 2])
    np.testing.assert_array_equal(m.unique_ancestors(anc, 2), [4, 3, 1])
    # k beyond the history follows back to the initial set
    np.testing.assert_array_equal(m.unique_ancestors(anc, 10), [4, 3, 1])
    np.testing.assert_array_equal(m.lineage_roots(anc), [4, 3, 1])
    with pytest.raises(ValueError, match="k"):
        m.unique_ancestors(anc, 0)


def test_eep_equation_3() -> None:
    w = np.array([0.5, 0.3, 0.2])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    anc = np.array([0, 0, 1])  # copies N = (2, 1, 0)
    # truth at particle 0: 0.5*0*2 + 0.3*1*1 + 0.2*2*0
    assert m.eep(w, poses, np.array([0.0, 0.0, 0.0]), anc) == pytest.approx(0.3)
    # truth at particle 2: 0.5*2*2 + 0.3*1*1 + 0
    assert m.eep(w, poses, np.array([2.0, 0.0, 1.0]), anc) == pytest.approx(2.3)
    # the paper's point: even weights and copies make EEP independent of where the truth is
    # on the segment's mirror points (0 vs 2)
    w2 = np.full(3, 1 / 3)
    anc2 = np.arange(3)
    assert m.eep(w2, poses, np.zeros(3), anc2) == pytest.approx(
        m.eep(w2, poses, np.array([2.0, 0.0, 0.0]), anc2)
    )


def test_grr_selection_distances() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 3.0, 0.0], [4.0, 0.0, 0.0]])
    sel = np.array([True, True, False, False])
    s, a = m.grr_selection_distances(poses, np.zeros(3), sel)
    assert s == pytest.approx(0.5) and a == pytest.approx(2.0)
    s, a = m.grr_selection_distances(poses, np.zeros(3), np.zeros(4, dtype=bool))
    assert math.isnan(s) and a == pytest.approx(2.0)


def test_aligned_position_rms_removes_a_rigid_motion_exactly() -> None:
    rng = np.random.default_rng(7)
    true = np.cumsum(rng.normal(size=(200, 3)), axis=0)
    angle, shift = 0.4, np.array([2.0, -1.5])
    c, s = math.cos(angle), math.sin(angle)
    est = true.copy()
    est[:, :2] = true[:, :2] @ np.array([[c, -s], [s, c]]).T + shift
    rms, rot, t = m.aligned_position_rms(est, true)
    assert rms == pytest.approx(0.0, abs=1e-9)
    assert rot == pytest.approx(-angle)  # the motion that undoes the estimate's rotation
    moved = (
        est[:, :2] @ np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]]).T
        + t
    )
    np.testing.assert_allclose(moved, true[:, :2], atol=1e-9)
    assert m.run_rms(m.position_errors(est, true)) > 1.0  # the raw error counts the motion


def test_aligned_position_rms_is_the_least_squares_optimum() -> None:
    rng = np.random.default_rng(8)
    true = np.cumsum(rng.normal(size=(100, 2)), axis=0)
    est = true + rng.normal(scale=0.3, size=true.shape)
    rms, rot, t = m.aligned_position_rms(est, true)
    assert rms <= m.run_rms(m.position_errors(est, true)) + 1e-12
    # no nearby rigid motion does better (a local optimum check of the closed form)
    for d_rot in (-1e-3, 1e-3):
        for d_t in (np.array([1e-3, 0.0]), np.array([0.0, -1e-3])):
            r2 = rot + d_rot
            rm = np.array([[math.cos(r2), -math.sin(r2)], [math.sin(r2), math.cos(r2)]])
            moved = est @ rm.T + t + d_t
            assert m.run_rms(np.hypot(*(moved - true).T)) >= rms


def test_aligned_position_rms_skips_nan_steps_and_checks_shapes() -> None:
    true = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    est = true + np.array([5.0, 5.0])
    est[1] = np.nan
    rms, _, t = m.aligned_position_rms(est, true)
    assert rms == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(t, [-5.0, -5.0], atol=1e-12)
    rms, rot, t = m.aligned_position_rms(est[:2], true[:2])  # one usable step
    assert math.isnan(rms) and math.isnan(rot) and np.isnan(t).all()
    with pytest.raises(ValueError, match="steps"):
        m.aligned_position_rms(est[:3], true)
    with pytest.raises(ValueError, match=r"\(T, 2\+\)"):
        m.aligned_position_rms(np.zeros(4), true)


def test_sudden_failures() -> None:
    e = np.ones(60)
    e[20:23] = 3.0  # one jump lasting three steps
    e[40] = 2.5  # a second, one-step jump
    onsets = m.failure_onsets(e, window=10)
    np.testing.assert_array_equal(np.flatnonzero(onsets), [20, 40])
    assert m.count_failures(e, window=10) == 2
    assert m.count_failures(e, window=10, min_error=5.0) == 0  # below the floor
    assert m.count_failures(e, window=10, factor=3.5) == 0  # not a large enough jump
    # a steady drift is not a failure, nor are NaN steps
    assert m.count_failures(1.0 + 0.05 * np.arange(200), window=10) == 0
    e2 = np.ones(30)
    e2[15] = np.nan
    assert m.count_failures(e2, window=5) == 0
    # a persistent jump counts once
    e3 = np.concatenate([np.ones(20), np.full(40, 5.0)])
    assert m.count_failures(e3, window=10) == 1
    # a jump inside the first window is not judged (no history)
    e4 = np.ones(30)
    e4[3] = 10.0
    assert m.count_failures(e4, window=10) == 0
    assert m.window_steps(5.0, np.full(10, 0.1)) == 50
    with pytest.raises(ValueError, match="factor"):
        m.failure_onsets(e, window=10, factor=1.0)
