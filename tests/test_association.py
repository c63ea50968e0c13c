"""Unknown data association: per-particle ML association, map growth, negative evidence, scoring."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import filters
from filters import kernels_ml
from filters.association import (
    CHI2_2DOF_999,
    AssociationBelief,
    AssociationParams,
    AssociationScorer,
    FastSLAM1ML,
    FastSLAM2ML,
    check_ml_observations,
)
from filters.landmark_store import LandmarkStore
from filters.landmarks import innovation, pose_jacobian, predict_observation
from filters.motion import bicycle_step, wrap_angle
from tests.corruption import assert_corrupted_particle_is_replaced

Q = np.diag([0.1**2, np.deg2rad(3.0) ** 2])
R = np.diag([0.05**2, np.deg2rad(1.0) ** 2])
WB = 0.5
MAX_RANGE = 5.0
FOV = np.pi


def _grid_landmarks(spacing: float = 3.0, extent: float = 9.0) -> np.ndarray:
    """Landmarks on a square grid (3 m apart), none within 1.5 m of the centre."""
    g = np.arange(-extent, extent + 1e-9, spacing)
    xx, yy = np.meshgrid(g, g)
    lms = np.column_stack([xx.ravel(), yy.ravel()])
    return lms[np.hypot(lms[:, 0], lms[:, 1]) > 1.5]


def _drive(
    seed: int, steps: int = 630, clutter_rate: float = 0.0, p_detect: float = 1.0, q=Q
):
    """A robot on a circle of radius ~5 m (one lap = 314 steps) among grid landmarks; a sensor
    with range 5 m and a 180 deg field of view, noise 0.05 m / 1 deg, detection probability
    ``p_detect`` and Poisson(``clutter_rate``) false detections per scan, uniform in the
    footprint; control noise covariance ``q``. Rows are shuffled (no ordering hint). Returns
    controls, per-step ``(k, 2)`` observations, per-step true ids (-1: false detection), true
    poses, dt."""
    rng = np.random.default_rng(seed)
    lms = _grid_landmarks()
    u_true = np.array([1.0, np.arcsin(WB / 5.0)])
    pose = np.array([5.0, 0.0, np.pi / 2])
    dt = 0.1
    truth, controls, obs, ids = [pose], [], [], []
    for _ in range(steps):
        pose = bicycle_step(pose, u_true, dt, WB)
        truth.append(pose)
        controls.append(u_true + rng.normal(size=2) * np.sqrt(np.diag(q)))
        d = lms - pose[:2]
        r = np.hypot(d[:, 0], d[:, 1])
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        vis = (r < MAX_RANGE) & (np.abs(b) <= FOV / 2) & (rng.uniform(size=r.size) < p_detect)
        sel = np.flatnonzero(vis)
        zr = r[sel] + rng.normal(size=sel.size) * np.sqrt(R[0, 0])
        zb = wrap_angle(b[sel] + rng.normal(size=sel.size) * np.sqrt(R[1, 1]))
        nc = rng.poisson(clutter_rate)
        zr = np.r_[zr, rng.uniform(0.2, MAX_RANGE, nc)]
        zb = np.r_[zb, rng.uniform(-FOV / 2, FOV / 2, nc)]
        tid = np.r_[sel, np.full(nc, -1)]
        perm = rng.permutation(tid.size)
        obs.append(np.column_stack([zr, zb])[perm])
        ids.append(tid[perm])
    return np.array(controls), obs, ids, np.array(truth), dt


def _ml(name: str, seed: int, n: int = 50, **assoc) -> filters.FastSLAMBase:
    return filters.make(
        name, n_particles=n, seed=seed, n_landmarks=8, control_cov=Q, obs_cov=R, wheelbase=WB,
        association="ml", association_params=assoc or None,
    )


def _score(flt, controls, obs, ids, truth, dt) -> tuple[AssociationScorer, AssociationBelief]:
    scorer = AssociationScorer(np.concatenate(ids))
    flt.reset(truth[0])
    for u, z in zip(controls, obs, strict=True):
        keys = flt.landmark_keys.copy()
        flt.step(u, z, dt)
        scorer.update(keys, flt.belief())
    return scorer, flt.belief()


# --------------------------------------------------------------------------- construction
def test_make_dispatches_on_association() -> None:
    f2 = filters.make("fastslam2", n_particles=4, association="ml")
    f1 = filters.make("fastslam1", n_particles=4, association="ml")
    assert type(f2) is FastSLAM2ML and isinstance(f2, filters.FastSLAM2)
    assert type(f1) is FastSLAM1ML and isinstance(f1, filters.FastSLAM1)
    assert f2.association == "ml" and f2.params == AssociationParams()
    known = filters.make("fastslam2", n_particles=4)
    assert type(known) is filters.FastSLAM2 and known.association == "known"
    assert type(filters.make("fastslam2", n_particles=4, association="known")) is filters.FastSLAM2


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"association": "nearest"}, ValueError, r"unknown association 'nearest'.*'known', 'ml'"),
        ({"association_params": {"gate": 4.0}}, ValueError, "only apply with association='ml'"),
        ({"association": "ml", "association_params": {"gate": -1.0}}, ValueError,
         r"'gate'.*must be > 0"),
        ({"association": "ml", "association_params": {"gate": 0.0}}, ValueError, "must be > 0"),
        ({"association": "ml", "association_params": {"gate": float("nan")}}, ValueError,
         "must be > 0"),
        ({"association": "ml", "association_params": {"gate": "big"}}, TypeError,
         "must be a real number"),
        ({"association": "ml", "association_params": {"new_landmark_likelihood": 0.0}},
         ValueError, r"'new_landmark_likelihood'.*finite and > 0"),
        ({"association": "ml", "association_params": {"new_landmark_likelihood": -0.1}},
         ValueError, "finite and > 0"),
        ({"association": "ml", "association_params": {"new_landmark_likelihood": np.inf}},
         ValueError, "finite and > 0"),
        ({"association": "ml", "association_params": {"prune": True}}, ValueError,
         "prune=True .* needs the sensor's max_range"),
        ({"association": "ml", "association_params": {"prune": "yes"}}, TypeError,
         r"\['prune'\] must be a bool"),
        ({"association": "ml", "association_params": {"max_range": 0.0}}, ValueError,
         r"\['max_range'\] must be finite and > min_range"),
        ({"association": "ml", "association_params": {"max_range": 3.0, "min_range": 4.0}},
         ValueError, "> min_range"),
        ({"association": "ml", "association_params": {"min_range": -1.0}}, ValueError,
         r"\['min_range'\] must be finite and >= 0"),
        ({"association": "ml", "association_params": {"max_range": 5.0, "fov": 7.0}},
         ValueError, r"\['fov'\] must be in \(0, 2 pi\]"),
        ({"association": "ml", "association_params": {"fov": 0.0}}, ValueError, "'fov'"),
        ({"association": "ml", "association_params": {"gating": 3.0}}, ValueError,
         r"unknown key\(s\) \['gating'\]; accepted: gate, new_landmark_likelihood"),
        ({"association": "ml", "association_params": [("gate", 3.0)]}, TypeError,
         "must be a mapping"),
        ({"association": "ml", "n_particles": 0}, ValueError, "n_particles must be positive"),
    ],
)
def test_bad_association_parameters_are_rejected(kwargs, exc, match) -> None:
    with pytest.raises(exc, match=match):
        filters.make("fastslam2", **kwargs)


def test_ml_class_rejects_known_association() -> None:
    with pytest.raises(ValueError, match="is the association='ml' filter"):
        FastSLAM2ML(association="known")


@pytest.mark.parametrize(
    ("obs", "match"),
    [
        ([[1.0, 2.0, 3.0, 4.0]], r"shape \(k, 2\) rows \(range, bearing\) or \(k, 3\)"),
        ([1.0, 0.2], r"shape \(k, 2\)"),
        ([[1.0, np.nan]], "row 0: range and bearing must be finite"),
        ([[2.0, 0.1], [0.0, 0.1]], "row 1: range must be > 0"),
        ([[3, -1.0, 0.1]], "row 0: range must be > 0"),
    ],
)
def test_bad_ml_observations_are_rejected(obs, match) -> None:
    f = filters.make("fastslam2", n_particles=3, association="ml")
    f.reset(np.zeros(3))
    with pytest.raises(ValueError, match=match):
        f.step([0.5, 0.0], obs, 0.1)


def test_observation_id_column_is_ignored() -> None:
    z = np.array([[3.0, 0.2], [4.0, -0.3]])
    with_ids = np.column_stack([[np.nan, -7.0], z])
    np.testing.assert_array_equal(check_ml_observations(with_ids), z)
    assert check_ml_observations([]).shape == (0, 2)
    a, b = (filters.make("fastslam2", n_particles=5, seed=1, association="ml") for _ in range(2))
    z2 = z * [1.0, 1.01]
    for f, first, second in ((a, z, z2), (b, with_ids, np.column_stack([[0, 1], z2]))):
        f.reset(np.zeros(3))
        f.step([0.5, 0.1], first, 0.1)
        f.step([0.5, 0.1], second, 0.1)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.last_associations, b.last_associations)


# --------------------------------------------------------------------------- kernels
def _random_maps(rng: np.random.Generator, n: int, cap: int):
    poses = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n),
                             rng.uniform(-np.pi, np.pi, n)])
    counts = rng.integers(0, cap + 1, n).astype(np.int64)
    lms = rng.uniform(-4, 4, (n, cap, 2)) + np.array([5.0, 0.0])
    a = rng.normal(size=(n, cap, 2, 2)) * 0.15
    covs = a @ np.swapaxes(a, -1, -2) + 0.005 * np.eye(2)
    b = rng.normal(size=(n, 3, 3)) * 0.05
    pose_cov = b @ np.swapaxes(b, -1, -2)
    return poses, pose_cov, counts, lms, covs


def test_block_gate_skips_only_blocks_without_a_pre_gate_pass() -> None:
    """Whenever the block test says "skip", no landmark of the block passes the range pre-gate
    ``(z - d)^2 <= gate * S00`` for any observation (every pose-covariance term included), on
    random blocks many of which lie just outside the gate; and it does skip most far blocks."""
    rng = np.random.default_rng(11)
    r = R
    skipped = near_misses = 0
    for trial in range(3000):
        centre = rng.uniform(-30, 30, 2)
        spread = rng.choice([0.01, 0.5, 3.0])
        mean = centre + rng.normal(size=(1, 16, 2)) * spread
        a = rng.normal(size=(1, 16, 2, 2)) * rng.choice([1e-3, 0.05, 0.5])
        cov = a @ np.swapaxes(a, -1, -2)
        q = rng.normal(size=(3, 3)) * rng.choice([0.0, 1e-3, 0.1])
        qc = q @ q.T
        x, y = rng.uniform(-5, 5, 2)
        d = np.hypot(*(mean[0] - [x, y]).T)
        gate = float(rng.choice([1.0, CHI2_2DOF_999, 100.0]))
        # observation ranges: some near the block's distances, at the gate's edge
        z = np.column_stack([np.abs(rng.choice(d, 5) + rng.normal(size=5) * rng.choice(
            [0.01, 1.0, 10.0])) + 1e-3, np.zeros(5)])  # fmt: skip
        box = np.empty((1, 5))
        kernels_ml._summarise(mean[0][None], cov[0][None], 0, box)
        qmax = max(qc[0, 0], qc[1, 1]) + abs(qc[0, 1])
        skip = kernels_ml._block_outside_gate(box[0], x, y, qmax, r[0, 0], gate, z,
                                              float(z[:, 0].max()))
        f = (mean[0] - [x, y]) / d[:, None]
        s00 = np.einsum("ji,jik,jk->j", f, cov[0], f) + np.einsum("ji,ik,jk->j", f, qc[:2, :2],
                                                                  f) + r[0, 0]
        passes = (z[:, 0][:, None] - d[None, :]) ** 2 <= gate * s00[None, :]
        if skip:
            skipped += 1
            assert not passes.any(), trial
            near_misses += bool(np.min(np.abs(z[:, 0][:, None] - d) - np.sqrt(gate * s00)) < 0.5)
    assert skipped > 300 and near_misses > 10, (skipped, near_misses)


def test_block_gate_never_skips_a_block_with_a_non_finite_entry() -> None:
    mean = np.full((1, 4, 2), 50.0)
    cov = np.tile(np.eye(2) * 1e-4, (1, 4, 1, 1))
    mean[0, 2, 1] = np.nan
    box = np.empty((1, 5))
    kernels_ml._summarise(mean, cov, 0, box)
    z = np.array([[1.0, 0.0]])
    out = kernels_ml._block_outside_gate
    assert not out(box[0], 0.0, 0.0, 0.0, R[0, 0], 9.0, z, 1.0)
    mean[0, 2, 1] = 50.0
    kernels_ml._summarise(mean, cov, 0, box)
    assert out(box[0], 0.0, 0.0, 0.0, R[0, 0], 9.0, z, 1.0)
    assert not out(box[0], np.nan, 0.0, 0.0, R[0, 0], 9.0, z, 1.0)
    assert not out(box[0], 0.0, 0.0, 0.0, R[0, 0], np.inf, z, 1.0)


@pytest.mark.parametrize("use_pose_cov", [False, True])
def test_associate_matches_numpy_reference(use_pose_cov: bool) -> None:
    """The compiled association equals a plain numpy computation of every pair's gate and
    likelihood followed by a Python greedy assignment (decreasing likelihood, exclusive)."""
    rng = np.random.default_rng(5)
    n, cap, k = 40, 12, 6
    poses, pose_cov, counts, lms, covs = _random_maps(rng, n, cap)
    gate, log_p0 = 9.0, np.log(0.02)
    # Observations near some landmarks of particle 0's map, seen from its pose, plus far ones.
    zp0, _ = predict_observation(poses[0], lms[0, :k])
    z = zp0 + rng.normal(size=(k, 2)) * [0.1, 0.05]
    z[:, 0] = np.abs(z[:, 0]) + 0.1
    z[:, 1] = wrap_angle(z[:, 1])
    st = LandmarkStore(1, n, cap, block=5)  # the maps in shared blocks, a partial last block
    st.load(0, lms, covs)
    box, valid = np.empty((st.n_blocks, 5)), np.zeros(st.n_blocks, dtype=bool)
    slots = kernels_ml.associate(poses, pose_cov, use_pose_cov, st.table[0], st.pool_mean,
                                 st.pool_cov, st.block, counts, z, R, gate, log_p0, box, valid)
    n_assoc = 0
    for p in range(n):
        m = int(counts[p])
        zp, hf = predict_observation(poses[p][None, :], lms[p, :m])
        s = hf @ covs[p, :m] @ np.swapaxes(hf, -1, -2) + R
        if use_pose_cov:
            hv = pose_jacobian(hf)
            s = s + hv @ pose_cov[p] @ np.swapaxes(hv, -1, -2)
        cands = []
        for j in range(m):
            si = np.linalg.inv(s[j])
            for o in range(k):
                v = innovation(z[o], zp[j])
                d2 = v @ si @ v
                ll = -0.5 * d2 - 0.5 * np.log(np.linalg.det(s[j])) - np.log(2 * np.pi)
                if d2 <= gate and ll >= log_p0:
                    cands.append((-ll, j, o))
        want = np.full(k, -1)
        used_j: set[int] = set()
        for _, j, o in sorted(cands):
            if want[o] < 0 and j not in used_j:
                want[o] = j
                used_j.add(j)
        np.testing.assert_array_equal(slots[p], want)
        n_assoc += int(np.count_nonzero(want >= 0))
    assert n_assoc >= k  # the test exercises associations, not only "new"


@pytest.mark.parametrize(("name", "steps"), [("fastslam1", 30), ("fastslam2", 120)])
def test_ml_equals_known_association_when_every_association_is_right(
    name: str, steps: int
) -> None:
    """On a short drive where every particle associates every observation correctly, the ML
    filter is the known-association filter: the same poses, weights and maps (to rounding; the
    new-landmark factor p0 is common to all particles). No resampling, so the comparison is
    step by step; control noise a fifth of the usual, and a drive short enough that no particle
    drifts out of a gate (asserted; without resampling FastSLAM 1.0's particles spread and its
    first missed re-observation comes at step 38)."""
    q = Q / 25
    controls, obs, ids, truth, dt = _drive(3, steps=steps, q=q)
    common = dict(n_particles=20, seed=4, control_cov=q, obs_cov=R, wheelbase=WB,
                  resample_threshold=1e-12)
    known = filters.make(name, n_landmarks=64, **common)
    ml = filters.make(name, n_landmarks=4, association="ml", **common)
    known.reset(truth[0])
    ml.reset(truth[0])
    scorer = AssociationScorer(np.concatenate(ids))
    all_ids = np.concatenate(ids)
    for u, z, tid in zip(controls, obs, ids, strict=True):
        keys = ml.landmark_keys.copy()
        known.step(u, np.column_stack([tid, z]), dt)
        ml.step(u, z, dt)
        scorer.update(keys, ml.belief())
        np.testing.assert_allclose(ml.poses, known.poses, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ml.log_weights, known.log_weights, rtol=0, atol=1e-9)
    assert scorer.accuracy == 1.0 and scorer.pairs == 20 * all_ids.size
    for p in range(20):
        m = int(ml.landmark_counts[p])
        lid = all_ids[ml.landmark_keys[p, :m]]
        np.testing.assert_allclose(ml.landmark_means[p, :m], known.landmark_means[p, lid],
                                   atol=1e-9)
        np.testing.assert_allclose(ml.landmark_covs[p, :m], known.landmark_covs[p, lid],
                                   atol=1e-12)


def test_one_landmark_takes_one_observation_per_step() -> None:
    """Two detections inside one landmark's gate in the same step: the likelier is fused, the
    other starts a new landmark (mutual exclusion)."""
    f = filters.make("fastslam1", n_particles=3, seed=0, control_cov=np.zeros((2, 2)),
                     obs_cov=R, association="ml")
    f.reset(np.zeros(3))
    f.step([0.0, 0.0], [[4.0, 0.0]], 0.1)
    f.step([0.0, 0.0], [[4.08, 0.0], [4.01, 0.0]], 0.1)
    np.testing.assert_array_equal(f.last_associations, [[-1, 0]] * 3)
    np.testing.assert_array_equal(f.landmark_counts, [2, 2, 2])
    np.testing.assert_array_equal(f.landmark_keys[:, :2], [[0, 1]] * 3)


@pytest.mark.parametrize("params", [{"gate": 1e-6}, {"new_landmark_likelihood": 1e6}])
def test_gate_and_new_landmark_threshold_decide_new_landmarks(params) -> None:
    f = filters.make("fastslam1", n_particles=3, seed=0, control_cov=np.zeros((2, 2)),
                     obs_cov=R, association="ml")
    g = filters.make("fastslam1", n_particles=3, seed=0, control_cov=np.zeros((2, 2)),
                     obs_cov=R, association="ml", association_params=params)
    for flt in (f, g):
        flt.reset(np.zeros(3))
        flt.step([0.0, 0.0], [[4.0, 0.0]], 0.1)
        flt.step([0.0, 0.0], [[4.02, 0.005]], 0.1)
    assert np.all(f.last_associations == 0) and np.all(f.landmark_counts == 1)
    assert np.all(g.last_associations == -1) and np.all(g.landmark_counts == 2)


def test_negative_evidence_removes_unobserved_landmarks_inside_the_footprint() -> None:
    """Landmarks ahead in range (A), behind outside a 180 deg field of view (B) and beyond
    the range (C). Two empty scans: A's counter goes 1 -> 0 -> -1 and it is removed, B and C
    are kept in order with their keys; a re-observed landmark's counter rises."""
    f = filters.make("fastslam1", n_particles=2, seed=0, control_cov=np.zeros((2, 2)),
                     obs_cov=R, association="ml",
                     association_params={"prune": True, "max_range": 5.0, "fov": np.pi})
    f.reset(np.zeros(3))
    f.step([0.0, 0.0], [[3.0, 0.0], [3.0, np.pi], [8.0, 0.3], [2.0, 1.0]], 0.1)  # A B C D
    np.testing.assert_array_equal(f.visibility_counters[:, :4], [[1, 1, 1, 1]] * 2)
    f.step([0.0, 0.0], [[2.0, 1.0]], 0.1)  # D re-observed
    np.testing.assert_array_equal(f.visibility_counters[:, :4], [[0, 1, 1, 2]] * 2)
    f.step([0.0, 0.0], [[2.0, 1.0]], 0.1)
    np.testing.assert_array_equal(f.landmark_counts, [3, 3])
    np.testing.assert_array_equal(f.landmark_keys[:, :4], [[1, 2, 3, -1]] * 2)
    np.testing.assert_array_equal(f.visibility_counters[:, :3], [[1, 1, 3]] * 2)
    assert f.belief().diagnostics["removed_landmarks"] == 1.0
    np.testing.assert_array_equal(f.landmark_means[:, 3], 0.0)


# --------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("name", ["fastslam2", "fastslam1"])
def test_ml_association_is_at_least_99_percent_correct_on_separated_landmarks(name: str) -> None:
    """Two laps (630 steps) among landmarks 3 m apart, about 4.3 detections per scan, 50
    particles, default parameters, seeds 0 and 1. Measured when written — FastSLAM 2.0:
    99.69 / 99.73 % of (particle, observation) pairs correct, 99.98 / 99.99 % weighted by
    particle weight; FastSLAM 1.0: 97.5 / 97.5 % unweighted (low-weight particles that drifted
    miss re-observations and are then resampled away), 99.99 / 99.99 % weighted. No pair was
    ever fused with the wrong landmark; every error was a missed re-observation. (Seeds 2 and 3,
    not asserted: FastSLAM 2.0 99.61 / 99.76 %, FastSLAM 1.0 97.54 / 97.13 % unweighted; FastSLAM
    1.0's seed-3 run ends with 22 duplicate landmarks in its best map, the others with <= 2.)
    Asserted: weighted accuracy >= 99 % for both filters; unweighted >= 99 % for FastSLAM 2.0,
    >= 95 % for FastSLAM 1.0; at most 2 spurious (duplicate) landmarks in the final map and none
    missed."""
    for seed in (0, 1):
        data = _drive(seed)
        scorer, b = _score(_ml(name, seed), *data)
        assert scorer.weighted_accuracy >= 0.99, (seed, scorer.weighted_accuracy)
        assert scorer.accuracy >= (0.99 if name == "fastslam2" else 0.95), (seed, scorer.accuracy)
        assert scorer.wrong <= 0.001 * scorer.pairs
        err = scorer.map_errors(b.landmark_keys)
        assert err.observed == 36 and err.missed == 0 and err.spurious <= 2, err


def test_negative_evidence_bounds_spurious_landmarks_under_clutter() -> None:
    """The same drive with 10 % missed detections and Poisson(1) false detections per scan
    (about 630 false against 2,400 true detections), FastSLAM 2.0, seeds 0 and 1. Measured
    when written: without pruning the best particle's final map holds 533 / 548 landmarks
    (497 / 512 spurious); with negative evidence (the sensor's 5 m / 180 deg footprint) 56 / 69
    (20 / 33 spurious: false detections made near the edge of the field of view that leave it
    before they can be missed twice), none missed, accuracy 99.35 / 99.65 %.
    Asserted, with pruning: at most 45 spurious, at most 1 missed, accuracy >= 99 %; without:
    more than 300 spurious."""
    for seed in (0, 1):
        data = _drive(seed, clutter_rate=1.0, p_detect=0.9)
        scorer, b = _score(
            _ml("fastslam2", seed, prune=True, max_range=MAX_RANGE, fov=FOV), *data
        )
        err = scorer.map_errors(b.landmark_keys)
        assert err.spurious <= 45 and err.missed <= 1, err
        assert scorer.accuracy >= 0.99, scorer.accuracy
        if seed == 0:
            scorer_np, b_np = _score(_ml("fastslam2", seed), *data)
            assert scorer_np.map_errors(b_np.landmark_keys).spurious > 300


# --------------------------------------------------------------------------- state, belief
def _run_clutter(n_landmarks: int, steps: int = 150, name: str = "fastslam2", **kw):
    controls, obs, _, truth, dt = _drive(2, steps=steps, clutter_rate=1.0, p_detect=0.9)
    f = filters.make(name, n_particles=30, seed=9, n_landmarks=n_landmarks,
                     control_cov=Q, obs_cov=R, wheelbase=WB, resampler="grr", association="ml",
                     association_params={"prune": True, "max_range": MAX_RANGE, "fov": FOV},
                     **kw)
    f.reset(truth[0])
    out, caps = [], []
    for u, z in zip(controls, obs, strict=True):
        f.step(u, z, dt)
        out.append(f.belief())
        caps.append(f.capacity)
    return f, out, caps


def _assert_same_beliefs(a: list[AssociationBelief], b: list[AssociationBelief]) -> None:
    for x, y in zip(a, b, strict=True):
        for name in ("pose_mean", "pose_cov", "weights", "particle_poses", "ancestors",
                     "associations", "landmark_keys", "landmark_counts", "landmark_means",
                     "landmark_covs"):
            assert np.array_equal(getattr(x, name), getattr(y, name)), name
        assert x.best_particle == y.best_particle


def test_one_seed_gives_bit_identical_runs() -> None:
    _, a, _ = _run_clutter(8)
    _, b, _ = _run_clutter(8)
    _assert_same_beliefs(a, b)


def test_capacity_grows_by_doubling_and_does_not_change_results() -> None:
    """Starting at one slot, the capacity doubles (or jumps to what a step needs) as maps grow,
    never shrinks, always holds the largest map; and the run is bit for bit the run that
    started with room for everything."""
    f, small, caps = _run_clutter(1)
    _, large, caps_large = _run_clutter(256)
    _assert_same_beliefs(small, large)
    assert set(caps_large) == {256}
    assert caps == sorted(caps) and caps[-1] > 8
    growth = [c for c, prev in zip(caps[1:], caps[:-1], strict=True) if c != prev]
    prev = caps[0]
    for c in growth:
        assert c == 2 * prev or c > 2 * prev, (prev, c)
        prev = c
    assert all(int(b.landmark_counts.max()) <= c for b, c in zip(small, caps, strict=True))
    assert f.landmark_means.shape[1] == f.capacity == f.landmark_keys.shape[1]


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
def test_results_do_not_depend_on_the_landmark_block_size(name: str) -> None:
    """The maps live in the shared copy-on-write block store: every belief and every particle's
    whole map, keys and counters are bit for bit the same for blocks of 1, 3 and 64 landmarks
    (a clutter run that resamples, grows its maps from one slot and prunes them), so no write
    through a shared block leaks into another particle's map."""
    runs = [_run_clutter(1, 100, name, landmark_block=b) for b in (1, 3, 64)]
    ref_f, ref_b, _ = runs[0]
    assert sum(b.diagnostics["removed_landmarks"] for b in ref_b) > 0
    assert sum(b.resampled for b in ref_b) > 10
    for f, b, _ in runs[1:]:
        _assert_same_beliefs(ref_b, b)
        for attr in ("landmark_means", "landmark_covs", "landmark_keys", "visibility_counters"):
            assert np.array_equal(getattr(ref_f, attr), getattr(f, attr)), attr


def test_resampling_shares_landmark_blocks_instead_of_copying() -> None:
    """After a resampling, the copies of one ancestor point to the same blocks (table rows
    equal), and a step writes only the blocks of the landmarks it touched: fewer blocks are in
    use than private copies of every particle's map would take."""
    f, beliefs, _ = _run_clutter(1, 60, landmark_block=2)
    st = f._store
    anc = beliefs[-1].ancestors
    assert beliefs[-1].resampled and np.unique(anc).size < anc.size
    rows = st.table[0]
    for a in np.unique(anc):
        same = np.flatnonzero(anc == a)
        assert (rows[same] == rows[same[0]]).all()
    private = int(np.sum(-(-f.landmark_counts // st.block)))  # blocks of N private maps
    assert st.live_blocks() < private, (st.live_blocks(), private)
    assert st.n_blocks < 4 * private


def test_belief_reports_the_best_particles_map_and_last_associations() -> None:
    f, beliefs, _ = _run_clutter(8, steps=60)
    b = beliefs[-1]
    assert isinstance(b, AssociationBelief)
    best = b.best_particle
    assert b.pre_resample_weights[b.ancestors[best]] == b.pre_resample_weights.max()
    m = int(f.landmark_counts[best])
    assert b.landmark_means.shape == (m, 2) and b.landmark_covs.shape == (m, 2, 2)
    assert b.seen.shape == (m,) and b.seen.all() and b.n_landmarks == m
    np.testing.assert_array_equal(b.landmark_means, f.landmark_means[best, :m])
    np.testing.assert_array_equal(b.landmark_keys, f.landmark_keys[best, :m])
    np.testing.assert_array_equal(b.landmark_counts, f.landmark_counts)
    assert b.associations.shape == (30, int(b.diagnostics["observations"]))
    np.testing.assert_array_equal(b.associations, f.last_associations)
    assert b.diagnostics["map_size_best"] == m
    assert f.seen.shape == (30, f.capacity)
    np.testing.assert_array_equal(f.seen.sum(axis=1), f.landmark_counts)


def test_ml_filter_survives_copy_and_pickle() -> None:
    controls, obs, _, truth, dt = _drive(4, steps=40)
    f = _ml("fastslam2", 0, n=10)
    f.reset(truth[0])
    for u, z in zip(controls[:20], obs[:20], strict=True):
        f.step(u, z, dt)
    g = copy.deepcopy(f)
    h = pickle.loads(pickle.dumps(f))
    assert type(g) is FastSLAM2ML and type(h) is FastSLAM2ML
    for flt in (f, g, h):
        for u, z in zip(controls[20:], obs[20:], strict=True):
            flt.step(u, z, dt)
    np.testing.assert_array_equal(f.poses, g.poses)
    np.testing.assert_array_equal(f.poses, h.poses)
    np.testing.assert_array_equal(f.landmark_keys, h.landmark_keys)


def test_reset_empties_every_map() -> None:
    f, _, _ = _run_clutter(1, steps=30)
    f.reset(np.zeros(3))
    assert f.capacity == 1 and np.all(f.landmark_counts == 0) and np.all(f.landmark_keys == -1)
    f.step([0.5, 0.0], [[3.0, 0.0]], 0.1)
    np.testing.assert_array_equal(f.landmark_keys[:, 0], 0)  # keys count from the reset


# --------------------------------------------------------------------------- scorer
def _fake_belief(assoc, weights) -> AssociationBelief:
    n = len(weights)
    w = np.asarray(weights, dtype=float)
    return AssociationBelief(
        step=1, pose_mean=np.zeros(3), pose_cov=np.eye(3), landmark_means=np.zeros((0, 2)),
        landmark_covs=np.zeros((0, 2, 2)), seen=np.zeros(0, bool), weights=w,
        log_weights=np.log(w), particle_poses=np.zeros((n, 3)), ess=float(n), resampled=False,
        ancestors=np.arange(n), distinct=n, pre_resample_weights=w,
        pre_resample_poses=np.zeros((n, 3)), associations=np.asarray(assoc, dtype=np.int64),
    )


def test_scorer_counts_correct_false_new_wrong_and_adoption() -> None:
    # Observation rows (keys): 0 -> landmark 5, 1 -> clutter, 2 -> 5, 3 -> 7, 4 -> 7, 5 -> 5.
    s = AssociationScorer([5, -1, 2, 7, 7, 5])
    empty = np.full((1, 1), -1)
    s.update(empty, _fake_belief([[-1, -1]], [1.0]))  # step 1: rows 0, 1 new: both correct-new
    assert (s.pairs, s.correct) == (1, 1)
    # Step 2 (rows 2, 3): particle 0 fuses row 2 (landmark 2) with the clutter-born key 1 ->
    # key 1 is adopted by landmark 2, correct; row 3 (landmark 7) new, correct.
    # Particle 1 fuses row 2 with key 0 (landmark 5): wrong; row 3 with key 1: wrong (now 2).
    keys = np.array([[0, 1], [0, 1]])
    s.update(keys, _fake_belief([[1, -1], [0, 1]], [0.75, 0.25]))
    assert s.labels[1] == 2
    assert (s.pairs, s.correct, s.wrong, s.false_new) == (5, 3, 2, 0)
    # Step 3 (rows 4, 5): particle 0 has keys 0 (5), 1 (2), 3 (7): row 4 (7) new -> false new;
    # row 5 (5) fused with key 0 -> correct.
    s.update(np.array([[0, 1, 3]]), _fake_belief([[-1, 0]], [1.0]))
    assert (s.pairs, s.correct, s.wrong, s.false_new) == (7, 4, 2, 1)
    assert s.accuracy == pytest.approx(4 / 7)
    assert s.weighted_accuracy == pytest.approx((1 + 0.75 * 2 + 1) / 5)
    assert s.clutter_pairs == 1 and s.clutter_association_rate == 0.0
    err = s.map_errors([0, 1, 3, 4])  # labels 5, 2, 7, 7
    assert (err.map_size, err.observed, err.represented) == (4, 3, 3)
    assert (err.spurious, err.missed) == (1, 0)
    assert s.map_errors([0]).missed == 2


def test_scorer_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="1-D"):
        AssociationScorer(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=">= 0, or -1"):
        AssociationScorer([0, -2])
    s = AssociationScorer([0])
    with pytest.raises(ValueError, match="more observations scored"):
        s.update(np.full((1, 1), -1), _fake_belief([[-1, -1]], [1.0]))
    with pytest.raises(ValueError, match="same N"):
        s.update(np.full((2, 1), -1), _fake_belief([[-1]], [1.0]))


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
def test_ml_corrupted_particle_gets_a_healthy_copy_and_the_belief_stays_finite(name: str) -> None:
    """A particle whose pose went NaN (injected) gets zero weight and a healthy particle's
    pose and map (the store row is copied), so no NaN reaches the belief; if every particle is
    corrupted the step raises FilterDivergedError."""
    f = filters.make(name, n_particles=8, seed=0, association="ml", resampler="systematic")
    f.reset(np.zeros(3))
    z = np.array([[3.0, 0.2], [4.0, -0.3]])
    u = [0.5, 0.0]
    assert_corrupted_particle_is_replaced(f, [(u, z, 0.1), (u, z * [0.97, 1.0], 0.1), (u, z, 0.1)])
