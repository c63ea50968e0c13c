"""The plain CSV log format (grr_env.replay.csv): parsing rules, errors, round trip, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import grr_env.cli
from grr_env.replay.csv import read_csv_log, write_csv_log
from grr_env.replay.log import clean_log, log_to_trace
from grr_env.replay.mrclam import load_mrclam, read_log
from tests.test_replay import make_replay_dataset


def _write(root: Path, name: str, text: str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / name).write_text(text)
    return root / name


def _small(root: Path, **override: str) -> Path:
    """A 4-interval log: odometry with a header, comments, blank lines and rows out of order."""
    files = {
        "odometry.csv": "t,v,omega\n# drive\n0.0, 1.0, 0.0\n0.2,1.0,0.1\n\n0.1 ,1.0,0.0\n"
        "0.3,1.0,0.0  # trailing comment\n0.4,0,0\n",
        "observations.csv": "# t,id,range,bearing\n0.15,2,3.0,0.1\n0.05,0,2.0,-0.2\n"
        "0.35,7,4.0,0.0\n",
        "groundtruth.csv": "T,X,Y,THETA\n-0.1,0,0,0\n0.5,0.5,0,0\n",
        "landmarks.csv": "id,x,y\n0,2,-0.4\n2,3,0.3\n",
    }
    files.update(override)
    for name, text in files.items():
        if text:
            _write(root, name, text)
    return root


def test_rows_sorted_comments_headers_and_unknown_ids(tmp_path: Path) -> None:
    log = clean_log(read_csv_log(_small(tmp_path / "log")))
    np.testing.assert_array_equal(log.odometry.rows[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4])
    assert [log.odometry.line(i) for i in range(5)] == [3, 6, 4, 7, 8]  # file lines follow
    # id 7 is not in landmarks.csv: dropped, counted and listed with its file:line
    assert log.meta["sightings_unknown_id"] == 1
    assert log.meta["unknown_id_rows"] == [
        f"{tmp_path / 'log' / 'observations.csv'}:4: landmark id 7 is not in landmarks.csv"
    ]
    np.testing.assert_array_equal(log.sightings.rows[:, :2], [[0.05, 0], [0.15, 2]])
    assert log.n_landmarks == 3 and log.landmarks is not None
    assert np.isnan(log.landmarks[1]).all()
    tr = log_to_trace(log, assign="interval")
    assert len(tr) == 4 and tr.n_landmarks == 3
    np.testing.assert_array_equal(tr.obs_offsets, [0, 1, 2, 2, 2])
    np.testing.assert_allclose(tr.controls[:, 1], [0.0, 0.0, 0.1, 0.0])


def test_without_landmarks_the_ids_define_the_map(tmp_path: Path) -> None:
    root = _small(tmp_path / "log", **{"landmarks.csv": "", "groundtruth.csv": ""})
    log = read_csv_log(root)
    assert log.n_landmarks == 8 and log.landmarks is None and log.groundtruth is None
    tr = log_to_trace(clean_log(log))
    assert tr.true_poses is None and tr.obs.shape[0] == 3


def test_a_timing_gap_is_cut_into_median_steps(tmp_path: Path) -> None:
    odo = "t,v,omega\n" + "".join(f"{0.1 * i:.1f},1,0\n" for i in range(6)) + "1.5,1,0\n1.6,0,0\n"
    root = _small(
        tmp_path / "log", **{"odometry.csv": odo, "groundtruth.csv": "0,0,0,0\n2,2,0,0\n"}
    )
    tr = log_to_trace(clean_log(read_csv_log(root)), assign="interval")
    assert tr.meta["timing_gaps"] == 1 and tr.meta["gap_substeps"] == 9
    assert tr.meta["longest_gap"] == pytest.approx(1.0)
    np.testing.assert_allclose(tr.dt, 0.1)
    np.testing.assert_allclose(tr.times[-1], 1.6)
    assert len(tr) == 16
    # the sighting at 0.35 s still lands in the step that contains it
    np.testing.assert_array_equal(np.diff(tr.obs_offsets)[:5], [1, 1, 0, 0, 0])
    untouched = log_to_trace(clean_log(read_csv_log(root)), gap_factor=None, assign="interval")
    assert len(untouched) == 7 and untouched.meta["timing_gaps"] == 0


@pytest.mark.parametrize(
    ("name", "text", "line", "message"),
    [
        ("odometry.csv", "t,v,omega\n0,1,0\n0.1,1\n", 3, "expected 3 columns, found 2"),
        ("odometry.csv", "0,1,0\n0.1,fast,0\n", 2, "column 2 is not a number: 'fast'"),
        ("odometry.csv", "0,1,0\n# c\n0.1,1,inf\n", 3, "column 3 is not finite"),
        ("observations.csv", "0.1,1.5,2,0\n", 1, "landmark id must be an integer"),
        ("observations.csv", "0.1,0,2,0\n0.2,-3,2,0\n", 2, "landmark id must be in 0..100000"),
        ("landmarks.csv", "0,1,1\n2,1,1\n0,3,3\n", 3, "repeated landmark id 0"),
        ("groundtruth.csv", "0,0,0\n", 1, "expected 4 columns"),
    ],
)
def test_malformed_rows_name_file_and_line(
    tmp_path: Path, name: str, text: str, line: int, message: str
) -> None:
    root = _small(tmp_path / "log", **{name: text})
    with pytest.raises(ValueError, match=message) as info:
        read_csv_log(root)
    assert f"{root / name}:{line}:" in str(info.value)


def test_missing_files(tmp_path: Path) -> None:
    root = _small(tmp_path / "log")
    (root / "odometry.csv").unlink()
    with pytest.raises(FileNotFoundError, match=r"no odometry\.csv"):
        read_csv_log(root)
    with pytest.raises(FileNotFoundError, match="no such log directory"):
        read_csv_log(tmp_path / "nowhere")
    root2 = _small(tmp_path / "log2", **{"observations.csv": "# none\n"})
    assert len(read_csv_log(root2).sightings) == 0


def test_a_log_round_trips_exactly(tmp_path: Path) -> None:
    data = make_replay_dataset(tmp_path / "MRCLAM_Synthetic")
    log = clean_log(read_log(data, 1))
    back = clean_log(read_csv_log(write_csv_log(tmp_path / "csv", log)))
    for a, b in ((log.odometry, back.odometry), (log.sightings, back.sightings)):
        np.testing.assert_array_equal(a.rows, b.rows)
    assert log.groundtruth is not None and back.groundtruth is not None
    np.testing.assert_array_equal(log.groundtruth.rows, back.groundtruth.rows)
    assert log.landmarks is not None and back.landmarks is not None
    np.testing.assert_array_equal(log.landmarks[:6], back.landmarks[:6])
    # the same trace from either format
    a, b = log_to_trace(log), log_to_trace(back)
    np.testing.assert_array_equal(a.controls, b.controls)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.obs_offsets, b.obs_offsets)
    np.testing.assert_array_equal(a.true_poses, b.true_poses)


def test_a_trace_round_trips(tmp_path: Path) -> None:
    data = make_replay_dataset(tmp_path / "MRCLAM_Synthetic")
    tr = load_mrclam(data, downsample=3)
    back = log_to_trace(clean_log(read_csv_log(write_csv_log(tmp_path / "csv", tr))))
    assert len(back) == len(tr) and back.n_landmarks == tr.n_landmarks
    np.testing.assert_array_equal(back.controls, tr.controls)
    np.testing.assert_allclose(back.dt, tr.dt, rtol=1e-12)
    np.testing.assert_array_equal(back.obs, tr.obs)
    np.testing.assert_array_equal(back.obs_offsets, tr.obs_offsets)
    assert back.true_poses is not None and tr.true_poses is not None
    np.testing.assert_allclose(back.true_poses, tr.true_poses, atol=1e-12)


def test_replay_a_csv_log_from_the_command_line(tmp_path: Path) -> None:
    data = make_replay_dataset(tmp_path / "MRCLAM_Synthetic")
    csv_dir = write_csv_log(tmp_path / "my_robot", clean_log(read_log(data, 1)))
    out = tmp_path / "out"
    code = grr_env.cli.main(["replay", "--format", "csv", str(csv_dir), "--out", str(out),
                             "--runs", "2", "--particles", "20", "--bootstrap", "200",
                             "--no-plots", "--noise", "default"])  # fmt: skip
    assert code == 0
    md = (out / "summary.md").read_text()
    assert "# Replay: my_robot, my_robot" in md and "| pose RMS [m] |" in md
