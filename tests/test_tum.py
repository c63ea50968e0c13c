"""TUM trajectory export (grr_env.tum) and agreement with evo's APE."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from filters.motion import unicycle_step, wrap_angle
from grr_env.metrics import position_errors, run_rms
from grr_env.replay.tum import read_tum, trace_timestamps, write_tum
from grr_env.trace import Trace
from tests.test_mrclam import DATASET7


def _trajectory(seed: int, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    times = 1_248_446_188.323 + np.cumsum(rng.uniform(0.005, 0.05, n))
    poses = np.column_stack(
        [rng.normal(0, 5, n), rng.normal(0, 5, n), rng.uniform(-np.pi, np.pi, n)]
    )
    poses[:4, 2] = [np.pi - 1e-9, -np.pi, 0.0, -np.pi / 2]  # near the wrap and axis-aligned
    return times, poses


def test_round_trip(tmp_path: Path) -> None:
    times, poses = _trajectory(0)
    path = tmp_path / "est.tum"
    write_tum(path, times, poses)
    t2, p2 = read_tum(path)
    np.testing.assert_allclose(t2, times, rtol=0, atol=1e-6)  # microsecond timestamps
    np.testing.assert_allclose(p2[:, :2], poses[:, :2], rtol=0, atol=1e-11)
    np.testing.assert_allclose(wrap_angle(p2[:, 2] - poses[:, 2]), 0.0, atol=1e-10)


def test_file_format(tmp_path: Path) -> None:
    path = tmp_path / "t.tum"
    write_tum(path, np.array([1.5, 2.0]), np.array([[1.0, 2.0, 0.0], [3.0, -4.0, np.pi / 2]]))
    lines = path.read_text().splitlines()
    assert lines[0].startswith("#")
    rows = np.array([[float(x) for x in ln.split(" ")] for ln in lines[1:]])
    assert rows.shape == (2, 8)
    np.testing.assert_allclose(rows[0], [1.5, 1, 2, 0, 0, 0, 0, 1])
    h = np.sqrt(0.5)
    np.testing.assert_allclose(rows[1], [2.0, 3, -4, 0, 0, 0, h, h], atol=1e-12)


def test_read_general_quaternion_yaw(tmp_path: Path) -> None:
    # a yaw of 0.7 rad composed with a small roll: read_tum keeps the yaw
    yaw, roll = 0.7, 0.05
    cy, sy, cr, sr = np.cos(yaw / 2), np.sin(yaw / 2), np.cos(roll / 2), np.sin(roll / 2)
    qw, qx, qy, qz = cy * cr, cy * sr, sy * sr, sy * cr  # q = q_yaw * q_roll
    path = tmp_path / "g.tum"
    path.write_text(f"# header\n0.0 1 2 0.3 {qx} {qy} {qz} {qw}\n")
    _, poses = read_tum(path)
    np.testing.assert_allclose(poses, [[1.0, 2.0, yaw]], atol=1e-12)


def test_malformed_rows_name_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.tum"
    path.write_text("# timestamp tx ty tz qx qy qz qw\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
    with pytest.raises(ValueError, match=r"bad\.tum:3: expected 8 columns, found 7"):
        read_tum(path)
    with pytest.raises(ValueError, match=r"poses must be \(T, 3\)"):
        write_tum(path, np.zeros(3), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        write_tum(path, np.zeros(1), np.full((1, 3), np.nan))


def rms_position_error(est: np.ndarray, true: np.ndarray) -> float:
    """The project's RMS position error (grr_env.metrics) of one trajectory."""
    return run_rms(position_errors(est, true))


def test_rms_position_error_by_hand() -> None:
    est = np.array([[3.0, 4.0, 1.0], [0.0, 0.0, -2.0], [1.0, 1.0, 0.0]])
    true = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    assert rms_position_error(est, true) == pytest.approx(np.sqrt((25.0 + 0.0 + 1.0) / 3))


def _evo_ape_rmse(ref_path: Path, est_path: Path) -> float:
    from evo.core import metrics, sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(ref_path))
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est, max_diff=1e-4)
    assert ref.num_poses == est.num_poses
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def test_evo_ape_agrees_with_rms_position_error(tmp_path: Path) -> None:
    pytest.importorskip("evo")
    times, true = _trajectory(1)
    rng = np.random.default_rng(2)
    est = true + np.column_stack(
        [rng.normal(0, 0.3, (len(times), 2)), rng.normal(0, 0.1, len(times))]
    )
    write_tum(tmp_path / "true.tum", times, true)
    write_tum(tmp_path / "est.tum", times, est)
    evo_rmse = _evo_ape_rmse(tmp_path / "true.tum", tmp_path / "est.tum")
    assert evo_rmse == pytest.approx(rms_position_error(est, true), abs=1e-9)
    # evo and our reader see the same poses
    _, est_back = read_tum(tmp_path / "est.tum")
    _, true_back = read_tum(tmp_path / "true.tum")
    assert evo_rmse == pytest.approx(rms_position_error(est_back, true_back), abs=1e-12)


def test_trace_timestamps() -> None:
    tr = Trace(
        motion_model="unicycle",
        initial_pose=np.zeros(3),
        controls=np.zeros((2, 2)),
        dt=np.array([0.5, 0.25]),
        obs=np.zeros((0, 3)),
        obs_offsets=np.zeros(3, dtype=np.intp),
        n_landmarks=1,
        meta={"start_time": 100.0},
    )
    np.testing.assert_allclose(trace_timestamps(tr), [100.0, 100.5, 100.75])


@pytest.mark.skipif(
    not (DATASET7 / "Robot1_Odometry.dat").is_file(),
    reason=f"MRCLAM Dataset 7 not found at {DATASET7}",
)
def test_dataset7_dead_reckoning_export_agrees_with_evo(tmp_path: Path) -> None:
    pytest.importorskip("evo")
    from grr_env.replay.mrclam import load_mrclam

    tr = load_mrclam(DATASET7, robot=2, t_end=300.0, downsample=5)
    assert tr.true_poses is not None
    est = np.empty_like(tr.true_poses)
    est[0] = tr.initial_pose
    for i in range(len(tr)):
        est[i + 1] = unicycle_step(est[i], tr.controls[i], float(tr.dt[i]))
    stamps = trace_timestamps(tr)
    write_tum(tmp_path / "true.tum", stamps, tr.true_poses)
    write_tum(tmp_path / "dr.tum", stamps, est)
    evo_rmse = _evo_ape_rmse(tmp_path / "true.tum", tmp_path / "dr.tum")
    ours = rms_position_error(est, tr.true_poses)
    assert ours > 0.05
    assert evo_rmse == pytest.approx(ours, abs=1e-9)
