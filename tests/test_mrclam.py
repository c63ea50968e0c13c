"""The MRCLAM loader (grr_env.mrclam) on small synthetic files and, where present, Dataset 7."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from filters.motion import unicycle_step, wrap_angle
from grr_env.metrics import position_errors, run_rms
from grr_env.replay import noise
from grr_env.replay.log import interpolate_poses
from grr_env.replay.mrclam import estimate_noise, load_mrclam
from grr_env.replay.tables import read_table
from grr_env.trace import Trace

#: Where the MRCLAM data are: $GRR_SLAM_DATA, else ../shared/data/mrclam from the project root.
DATA_ROOT = Path(
    os.environ.get("GRR_SLAM_DATA")
    or Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mrclam"
)
DATASET7 = DATA_ROOT / "MRCLAM_Dataset7"
needs_dataset7 = pytest.mark.skipif(
    not (DATASET7 / "Robot1_Odometry.dat").is_file(),
    reason=f"MRCLAM Dataset 7 not found at {DATASET7}",
)

HEADER = (
    "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\n"
    "# synthetic file written by tests/test_mrclam.py\n"
    "# {what}\n"
    "# {columns}\n"
)
# Dataset 7's barcode table: subjects 1-5 robots, 6-20 landmarks.
BARCODES = [5, 14, 41, 32, 23, 63, 81, 7, 70, 45, 27, 18, 54, 61, 90, 36, 16, 9, 72, 25]


def _write(path: Path, what: str, columns: str, rows: list[str]) -> Path:
    path.write_text(HEADER.format(what=what, columns=columns) + "".join(r + "\n" for r in rows))
    return path


def make_dataset(root: Path, **override: list[str]) -> Path:
    """A tiny dataset for robot 1 with tabs, spaces, comments and a blank line.

    Odometry at t = 10.0, 10.1, 10.3, 10.4, 10.6 (4 intervals); ground truth at 9.9 .. 10.7 every
    0.2 s, moving +1 m/s in x with heading 0.1 rad/s; landmarks for subjects 6-19 (20 missing).
    """
    root.mkdir(parents=True, exist_ok=True)
    rows = {
        "barcodes": [f"{s:3d} \t {b:3d}" for s, b in enumerate(BARCODES, start=1)],
        "landmarks": [
            f" {s} \t {float(s):.8f} \t {float(-s):.8f} \t 0.0001 \t 0.0002" for s in range(6, 20)
        ],
        "odometry": [
            "10.000\t 0.5 \t 0.10",
            "10.100 \t 1.0 \t 0.20",
            "# a comment in the middle",
            "10.300\t1.5\t-0.30",
            "",
            "10.400   2.0   0.00",
            "10.600\t0.0\t0.00",
        ],
        "groundtruth": [
            f"{9.9 + 0.2 * i:.3f}\t{1.0 * (0.2 * i - 0.1):.6f}\t 2.000000 \t {0.1 * (0.2 * i):.6f}"
            for i in range(5)
        ],
        "measurements": [
            "10.000\t 63 \t 1.0 \t 0.0",  # landmark 0, at the first step time: outside
            "10.040\t 81 \t 2.0 \t 0.1",  # landmark 1 -> step 0
            "10.100\t  7 \t 3.0 \t 0.2",  # landmark 2 at a step time -> step 0 (interval)
            "10.100\t 14 \t 4.0 \t 0.3",  # robot 2: dropped
            "10.250\t 99 \t 5.0 \t 0.4",  # unknown barcode: dropped
            "10.250\t 25 \t 6.0 \t 0.5",  # landmark 14 (subject 20) -> step 1
            "10.390\t  5 \t 7.0 \t 0.6",  # robot 1 itself: dropped
            "10.390\t 72 \t 8.0 \t 0.7",  # landmark 13 -> step 2
            "10.600\t 63 \t 9.0 \t 0.8",  # landmark 0 at the last step time -> step 3
            "10.650\t 52 \t 9.5 \t 0.9",  # unknown barcode, after the end
        ],
    }
    rows.update(override)
    _write(
        root / "Barcodes.dat", "Barcode Data Format:", "# Subject #    Barcode #", rows["barcodes"]
    )
    _write(
        root / "Landmark_Groundtruth.dat",
        "Landmark Groundtruth Data Format:",
        "# Subject #    x [m]    y [m]    x std-dev [m]    y std-dev [m]",
        rows["landmarks"],
    )
    _write(
        root / "Robot1_Odometry.dat",
        "Odometry Data Format:",
        "# Time [s]    forward velocity [m/s]    angular velocity[rad/s]",
        rows["odometry"],
    )
    _write(
        root / "Robot1_Groundtruth.dat",
        "Robot Groundtruth Data Format:",
        "# Time [s]    x [m]    y [m]    orientation [rad]",
        rows["groundtruth"],
    )
    _write(
        root / "Robot1_Measurement.dat",
        "Measurement Data Format:",
        "# Time [s]    Subject #    range [m]    bearing [rad]",
        rows["measurements"],
    )
    return root


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    return make_dataset(tmp_path / "MRCLAM_Synthetic")


# --- the synthetic dataset ----------------------------------------------------------------------


def test_steps_controls_and_times(dataset: Path) -> None:
    tr = load_mrclam(dataset, robot=1, assign="interval")  # exact: tests/test_replay_timing.py
    assert isinstance(tr, Trace)
    assert tr.motion_model == "unicycle"
    assert len(tr) == 4
    np.testing.assert_allclose(tr.dt, [0.1, 0.2, 0.1, 0.2], atol=1e-9)
    np.testing.assert_allclose(tr.controls, [[0.5, 0.1], [1.0, 0.2], [1.5, -0.3], [2.0, 0.0]])
    assert tr.meta["start_time"] == pytest.approx(10.0)
    assert tr.meta["end_time"] == pytest.approx(10.6)
    assert tr.meta["robot"] == 1
    assert tr.meta["dataset"] == "MRCLAM_Synthetic"
    assert tr.n_landmarks == 15


def test_sightings_mapped_dropped_and_counted(dataset: Path) -> None:
    tr = load_mrclam(dataset, robot=1, assign="interval")
    np.testing.assert_array_equal(tr.obs_offsets, [0, 2, 3, 4, 5])
    np.testing.assert_array_equal(tr.obs[:, 0], [1, 2, 14, 13, 0])  # subject - 6
    np.testing.assert_allclose(tr.obs[:, 1:], [[2, 0.1], [3, 0.2], [6, 0.5], [8, 0.7], [9, 0.8]])
    m = tr.meta
    assert m["sightings_total"] == 10
    assert m["sightings_kept"] == 5
    assert m["sightings_robot"] == 2
    assert m["sightings_unknown_barcode"] == 2
    assert m["unknown_barcodes"] == [52, 99]
    assert m["sightings_outside_window"] == 1
    assert m["landmark_subjects"] == list(range(6, 21))
    assert m["landmark_barcodes"] == BARCODES[5:]
    assert m["obs_lag_max"] == pytest.approx(0.06)


def test_nearest_assignment(dataset: Path) -> None:
    tr = load_mrclam(dataset, robot=1, assign="nearest")
    # step times 10.0 | 10.1, 10.3, 10.4, 10.6: 10.0 and 10.04 are nearest the start (dropped),
    # 10.1 -> step 0, 10.25 -> 10.3 (step 1), 10.39 -> 10.4 (step 2), 10.6 -> step 3.
    np.testing.assert_array_equal(tr.obs_offsets, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(tr.obs[:, 0], [2, 14, 13, 0])
    assert tr.meta["sightings_outside_window"] == 2
    with pytest.raises(ValueError, match="assign must be one of exact, interval, nearest"):
        load_mrclam(dataset, assign="closest")


def test_landmark_ground_truth(dataset: Path) -> None:
    tr = load_mrclam(dataset)
    assert tr.landmarks is not None
    assert tr.landmarks.shape == (15, 2)
    np.testing.assert_allclose(tr.landmarks[:14], np.column_stack([np.arange(6, 20)] * 2) * [1, -1])
    assert np.isnan(tr.landmarks[14]).all()  # subject 20 not in the file


def test_groundtruth_interpolated_by_hand(dataset: Path) -> None:
    tr = load_mrclam(dataset, assign="interval")
    assert tr.true_poses is not None
    # ground truth: x = t - 10, y = 2, theta = 0.1 (t - 9.9) at t = 9.9, 10.1, ..., 10.7
    t = np.array([10.0, 10.1, 10.3, 10.4, 10.6])
    expected = np.column_stack([t - 10.0, np.full(5, 2.0), 0.1 * (t - 9.9)])
    np.testing.assert_allclose(tr.true_poses, expected, atol=1e-9)
    np.testing.assert_allclose(tr.initial_pose, expected[0], atol=1e-9)


def test_heading_interpolated_on_the_circle() -> None:
    gt = np.array([[0.0, 0.0, 0.0, 3.0], [1.0, 1.0, 2.0, -3.0], [2.0, 3.0, 2.0, -2.0]])
    p = interpolate_poses(gt, np.array([0.5, 0.25, 1.5]))
    # 3.0 -> -3.0 is a turn of 2*pi - 6 = 0.2832 rad through pi, not -6 rad through 0
    np.testing.assert_allclose(p[:, :2], [[0.5, 1.0], [0.25, 0.5], [2.0, 2.0]])
    np.testing.assert_allclose(
        wrap_angle(
            p[:, 2] - np.array([3.0 + 0.5 * (2 * np.pi - 6), 3.0 + 0.25 * (2 * np.pi - 6), -2.5])
        ),
        0.0,
        atol=1e-12,
    )
    assert (p[:, 2] >= -np.pi).all() and (p[:, 2] < np.pi).all()
    with pytest.raises(ValueError, match="outside the ground-truth span"):
        interpolate_poses(gt, np.array([2.5]))


def test_downsample_averages_controls_over_time(dataset: Path) -> None:
    tr = load_mrclam(dataset, downsample=3, assign="interval")
    assert len(tr) == 2  # 4 intervals -> one of 3 and a shorter final one
    np.testing.assert_allclose(tr.dt, [0.4, 0.2], atol=1e-9)
    v = (0.5 * 0.1 + 1.0 * 0.2 + 1.5 * 0.1) / 0.4
    w = (0.1 * 0.1 + 0.2 * 0.2 - 0.3 * 0.1) / 0.4
    np.testing.assert_allclose(tr.controls, [[v, w], [2.0, 0.0]])
    # sightings in (10.0, 10.4] -> step 0, (10.4, 10.6] -> step 1
    np.testing.assert_array_equal(tr.obs_offsets, [0, 4, 5])
    assert tr.true_poses is not None
    np.testing.assert_allclose(tr.true_poses[:, 0], [0.0, 0.4, 0.6], atol=1e-9)
    # the control covariance follows the step length (white-noise equivalent)
    np.testing.assert_allclose(tr.model["control_cov"], noise.default_model().control_cov(0.3))


def test_time_window(dataset: Path) -> None:
    # relative to the first odometry sample
    tr = load_mrclam(dataset, t_start=0.05, t_end=0.45, assign="interval")
    assert tr.meta["start_time"] == pytest.approx(10.1)
    assert tr.meta["end_time"] == pytest.approx(10.4)
    np.testing.assert_allclose(tr.controls, [[1.0, 0.2], [1.5, -0.3]])
    np.testing.assert_array_equal(tr.obs[:, 0], [14, 13])
    with pytest.raises(ValueError, match="fewer than 2 odometry samples"):
        load_mrclam(dataset, t_start=0.15, t_end=0.25)


def test_odometry_beyond_groundtruth_is_cut(tmp_path: Path) -> None:
    root = make_dataset(
        tmp_path / "d", odometry=["9.800 0.1 0.0", "10.000 0.2 0.0", "10.700 0.3 0"]
    )
    tr = load_mrclam(root, assign="interval")  # ground truth spans 9.9 .. 10.7
    assert len(tr) == 1
    assert tr.meta["odometry_outside_groundtruth"] == 1
    np.testing.assert_allclose(tr.controls, [[0.2, 0.0]])


def test_repeated_odometry_time_keeps_the_last_row(tmp_path: Path) -> None:
    odo = [
        "10.0 0.5 0.1",
        "10.1 1.0 0.2",
        "10.1 9.0 0.9",
        "10.3 1.5 -0.3",
        "10.3 1.5 -0.3",
        "10.4 0 0",
    ]
    tr = load_mrclam(make_dataset(tmp_path / "d", odometry=odo), assign="interval")
    assert tr.meta["odometry_repeated_times"] == 2
    np.testing.assert_allclose(tr.dt, [0.1, 0.2, 0.1], atol=1e-9)
    np.testing.assert_allclose(tr.controls, [[0.5, 0.1], [9.0, 0.9], [1.5, -0.3]])


def test_noise_model_in_trace(dataset: Path) -> None:
    tr = load_mrclam(dataset, assign="interval")
    params = tr.filter_params()
    assert params["motion"] == "unicycle"
    assert params["n_landmarks"] == 15
    np.testing.assert_allclose(params["obs_cov"], noise.DEFAULT_OBS_COV)
    np.testing.assert_allclose(
        params["control_cov"],
        np.diag([noise.ODOMETRY_V_SIGMA**2, noise.ODOMETRY_OMEGA_SIGMA**2]) * 1.0 / 0.15,
    )
    given = load_mrclam(
        dataset, assign="interval", control_cov=np.eye(2) * 0.01, obs_cov=np.diag([0.04, 0.001])
    )
    np.testing.assert_allclose(given.model["control_cov"], np.eye(2) * 0.01)
    np.testing.assert_allclose(given.model["obs_cov"], np.diag([0.04, 0.001]))
    with pytest.raises(ValueError, match="obs_cov must be symmetric positive definite"):
        load_mrclam(dataset, obs_cov=np.diag([0.04, -1.0]))


def test_trace_save_load_round_trip(dataset: Path, tmp_path: Path) -> None:
    tr = load_mrclam(dataset)
    tr.save(tmp_path / "t.npz")
    back = Trace.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.obs, tr.obs)
    np.testing.assert_array_equal(back.obs_offsets, tr.obs_offsets)
    assert back.meta == tr.meta


# --- strict parsing -----------------------------------------------------------------------------

# (file, rows override, 1-based line number of the culprit: 4 header lines come first)
BAD_FILES = [
    ("odometry", ["10.0 0.5 0.1", "10.1 1.0"], "Robot1_Odometry.dat", 6, "expected 3 columns"),
    (
        "odometry",
        ["10.0 0.5 0.1", "10.1 1.0 0.2 7"],
        "Robot1_Odometry.dat",
        6,
        "expected 3 columns",
    ),
    ("odometry", ["10.0 0.5 0.1", "# c", "10.1 abc 0.2"], "Robot1_Odometry.dat", 7, "not a number"),
    ("odometry", ["10.0 0.5 0.1", "10.1 nan 0.2"], "Robot1_Odometry.dat", 6, "not finite"),
    ("odometry", ["10.0 0.5 0.1", "10.2 1 0", "", "10.1 1 0"], "Robot1_Odometry.dat", 8, "earlier"),
    (
        "groundtruth",
        ["9.9 0 0 0", "10.5 0 0 inf", "10.7 0 0 0"],
        "Robot1_Groundtruth.dat",
        6,
        "not finite",
    ),
    (
        "groundtruth",
        ["9.9 0 0 0", "10.7 0 0 0", "10.6 0 0 0"],
        "Robot1_Groundtruth.dat",
        7,
        "earlier",
    ),
    (
        "measurements",
        ["10.2 63 1.0 0.0", "10.1 63 1.0 0.0"],
        "Robot1_Measurement.dat",
        6,
        "earlier",
    ),
    ("measurements", ["10.2 63.5 1.0 0.0"], "Robot1_Measurement.dat", 5, "must be an integer"),
    ("measurements", ["10.2\t63\t1.0\t0.0\t"], None, None, None),  # trailing tab is fine
    ("barcodes", ["1 5", "2 5"], "Barcodes.dat", 6, "repeated barcode # 5"),
    ("barcodes", ["1 5", "21 6"], "Barcodes.dat", 6, "subject # must be in 1..20"),
    ("landmarks", ["6 1 2 0 0", "5 1 2 0 0"], "Landmark_Groundtruth.dat", 6, "must be in 6..20"),
    ("landmarks", ["6 1 2 0 0", "6 1 2 0 0"], "Landmark_Groundtruth.dat", 6, "repeated landmark"),
]


@pytest.mark.parametrize(("key", "rows", "fname", "line", "message"), BAD_FILES)
def test_malformed_input_names_file_and_line(
    tmp_path: Path, key: str, rows: list[str], fname: str | None, line: int | None, message: str
) -> None:
    root = make_dataset(tmp_path / "d", **{key: rows})
    if fname is None:
        load_mrclam(root)
        return
    with pytest.raises(ValueError, match=message) as info:
        load_mrclam(root)
    assert f"{root / fname}:{line}:" in str(info.value)


def test_read_table_edge_cases(tmp_path: Path) -> None:
    p = tmp_path / "t.dat"
    p.write_text("# only comments\n\n")
    with pytest.raises(ValueError, match="no data rows"):
        read_table(p, 3)
    p.write_bytes(b"1 2 3\n4 \xff 6\n")
    with pytest.raises(ValueError, match=r"t.dat:2: not UTF-8"):
        read_table(p, 3)
    p.write_text("1 2 3 # trailing comment\r\n4\t5 6\r\n")
    np.testing.assert_array_equal(read_table(p, 3), [[1, 2, 3], [4, 5, 6]])
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_table(tmp_path / "missing.dat", 3)


def test_bad_arguments(dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="robot must be a positive integer"):
        load_mrclam(dataset, robot=0)
    with pytest.raises(ValueError, match="robot must be a positive integer"):
        load_mrclam(dataset, robot=True)
    with pytest.raises(FileNotFoundError, match=r"Robot2_Odometry\.dat"):
        load_mrclam(dataset, robot=2)
    with pytest.raises(ValueError, match="downsample must be >= 1"):
        load_mrclam(dataset, downsample=0)
    with pytest.raises(TypeError, match="downsample must be an int"):
        load_mrclam(dataset, downsample=2.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="t_end"):
        load_mrclam(dataset, t_start=0.3, t_end=0.3)
    with pytest.raises(ValueError, match="t_start must be a finite"):
        load_mrclam(dataset, t_start=float("nan"))
    with pytest.raises(FileNotFoundError, match="no such dataset directory"):
        load_mrclam(tmp_path / "nowhere")


def test_estimate_noise_recovers_synthetic_bias(tmp_path: Path) -> None:
    # 60 s straight drive at a true 0.1 m/s while the log commands 0.11 m/s; a landmark sighted
    # with a +0.05 m range offset and a -0.01 rad bearing offset.
    t = np.round(np.arange(0.0, 60.0, 0.01), 3)
    odo = [f"{ti:.3f}\t0.110\t0.000" for ti in t]
    gt = [f"{ti:.3f}\t{0.1 * ti:.6f}\t0.0\t0.0" for ti in t]
    ts = t[::50][1:]
    rng = np.hypot(10.0 - 0.1 * ts, 1.0)
    brg = np.arctan2(1.0, 10.0 - 0.1 * ts)
    meas = [
        f"{a:.3f}\t63\t{r + 0.05:.6f}\t{b - 0.01:.6f}" for a, r, b in zip(ts, rng, brg, strict=True)
    ]
    landmarks = ["6 10.0 1.0 0 0"]
    root = make_dataset(
        tmp_path / "n", odometry=odo, groundtruth=gt, measurements=meas, landmarks=landmarks
    )
    est = estimate_noise(root, robot=1)
    assert est["v_bias"] == pytest.approx(0.01, abs=1e-6)
    assert est["omega_bias"] == pytest.approx(0.0, abs=1e-9)
    assert est["range_bias"] == pytest.approx(0.05, abs=1e-5)
    assert est["bearing_bias"] == pytest.approx(-0.01, abs=1e-5)
    assert est["n_sightings"] == len(ts)
    assert est["v_psd"] == pytest.approx(est["v_sigma"] ** 2 * est["window"])


# --- Dataset 7 ----------------------------------------------------------------------------------


def _dead_reckoning(tr: Trace) -> np.ndarray:
    poses = np.empty((len(tr) + 1, 3))
    poses[0] = tr.initial_pose
    for i in range(len(tr)):
        poses[i + 1] = unicycle_step(poses[i], tr.controls[i], float(tr.dt[i]))
    return poses


@needs_dataset7
def test_dataset7_robot1_loads_with_documented_counts() -> None:
    tr = load_mrclam(DATASET7, robot=1, downsample=10)
    m = tr.meta
    assert m["sightings_total"] == 3228
    assert m["sightings_kept"] + m["sightings_robot"] + m["sightings_unknown_barcode"] == 3228
    assert m["sightings_kept"] == 2578
    assert m["sightings_robot"] == 650
    assert 880.0 < tr.times[-1] < 900.0
    assert tr.true_poses is not None and tr.landmarks is not None
    assert np.isfinite(tr.landmarks).all()
    assert set(np.unique(tr.obs[:, 0]).astype(int)) <= set(range(15))
    ranges = tr.obs[:, 1]
    assert 0.5 < ranges.min() and ranges.max() < 10.0
    # ground truth is continuous at the step times (no jumps above 0.5 m per step)
    assert np.hypot(*np.diff(tr.true_poses[:, :2], axis=0).T).max() < 0.5


@needs_dataset7
def test_dataset7_dead_reckoning_is_sane() -> None:
    tr = load_mrclam(DATASET7, robot=1)
    assert len(tr) > 50_000
    assert tr.true_poses is not None
    est = _dead_reckoning(tr)
    err = np.hypot(*(est[:, :2] - tr.true_poses[:, :2]).T)
    early = tr.times <= 30.0
    # the commands explain the first 30 s to within 0.3 m and the whole run to a few metres
    assert err[early].max() < 0.3
    assert 0.5 < run_rms(position_errors(est, tr.true_poses)) < 8.0
    # driving distance from the commands matches Vicon's to 15% (Dataset 7 robot 1: 55.3 vs 51 m)
    commanded = np.sum(np.abs(tr.controls[:, 0]) * tr.dt)
    vicon = np.hypot(*np.diff(tr.true_poses[::10, :2], axis=0).T).sum()
    assert commanded == pytest.approx(vicon, rel=0.15)


@needs_dataset7
def test_dataset7_noise_constants_are_robot1_estimates() -> None:
    est = estimate_noise(DATASET7, robot=1)
    for key, const in [
        ("v_bias", noise.ODOMETRY_V_BIAS),
        ("v_sigma", noise.ODOMETRY_V_SIGMA),
        ("omega_bias", noise.ODOMETRY_OMEGA_BIAS),
        ("omega_sigma", noise.ODOMETRY_OMEGA_SIGMA),
        ("range_bias", noise.RANGE_BIAS),
        ("range_sigma", noise.RANGE_SIGMA),
        ("bearing_bias", noise.BEARING_BIAS),
        ("bearing_sigma", noise.BEARING_SIGMA),
    ]:
        assert est[key] == pytest.approx(const, rel=5e-3, abs=5e-6), key


@needs_dataset7
def test_dataset7_robots_with_repeated_odometry_times() -> None:
    tr = load_mrclam(DATASET7, robot=5, t_end=120.0)
    assert tr.meta["odometry_repeated_times"] == 11  # counted over the whole file
    assert (tr.dt > 0).all()
