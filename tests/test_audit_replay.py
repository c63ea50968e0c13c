"""Hostile and damaged log files: every problem is an error naming ``file:line``, nothing is
dropped or re-ordered without being counted, and valid data load as before (audit of the
real-data loaders: grr_env.replay.csv, .mrclam, .log, .tum)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from grr_env.replay.csv import read_csv_log
from grr_env.replay.log import clean_log, log_to_trace
from grr_env.replay.mrclam import load_mrclam, read_log
from grr_env.replay.runner import trace_fingerprint
from grr_env.replay.tum import read_tum, write_tum
from grr_env.trace import Trace
from tests.test_mrclam import DATASET7, make_dataset, needs_dataset7

BOM = b"\xef\xbb\xbf"
CSV = {
    "odometry.csv": "t,v,omega\n0.0,1.0,0.0\n0.1,1.0,0.1\n0.2,1.0,0.0\n0.3,1.0,0.0\n0.4,0,0\n",
    "observations.csv": "t,id,range,bearing\n0.05,0,2.0,-0.2\n0.15,2,3.0,0.1\n0.35,1,4.0,0.0\n",
    "groundtruth.csv": "t,x,y,theta\n-0.1,0,0,0\n0.5,0.5,0,0\n",
    "landmarks.csv": "id,x,y\n0,2,-0.4\n1,1,1\n2,3,0.3\n",
}


def _csv_log(root: Path, **override: str | bytes | None) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    files: dict[str, str | bytes | None] = {**CSV, **override}
    for name, text in files.items():
        if text is None:
            continue
        (root / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    return root


def _trace(root: Path) -> Trace:
    return log_to_trace(clean_log(read_csv_log(root)))


# --- CSV ----------------------------------------------------------------------------------------


def test_csv_with_an_excel_byte_order_mark_loads_like_without(tmp_path: Path) -> None:
    plain = _trace(_csv_log(tmp_path / "plain"))
    boms: dict[str, str | bytes | None] = {n: BOM + t.encode() for n, t in CSV.items()}
    with_bom = _trace(_csv_log(tmp_path / "bom", **boms))
    assert trace_fingerprint(with_bom) == trace_fingerprint(plain)


@pytest.mark.parametrize(
    ("name", "text", "line", "message"),
    [
        # Python's float() reads these; no CSV writer means them
        ("odometry.csv", "0,1,0\n0.1,1_0,0\n0.4,0,0\n", 2, "column 2 is not a number: '1_0'"),
        ("observations.csv", "0.1,0,\uff12,0\n", 1, "column 3 is not a number"),
        ("observations.csv", "0.1,0,2,\u0661\n", 1, "column 4 is not a number"),
        # an id too large for int64 was reported as -9223372036854775808
        ("observations.csv", "0.1,1e20,2,0\n", 1, r"landmark id must be in 0..100000, got 1e\+20"),
        ("landmarks.csv", "0,1,1\n1e20,2,2\n", 2, r"got 1e\+20"),
        # old Mac line endings: one 13-field "line" before
        ("odometry.csv", "0,1,0\r0.1,1,0\r0.4,0,0\r", 1, r"carriage return \(\\r\) not followed"),
    ],
)
def test_csv_values_python_accepts_but_the_format_does_not(
    tmp_path: Path, name: str, text: str, line: int, message: str
) -> None:
    root = _csv_log(tmp_path / "log", **{name: text})
    with pytest.raises(ValueError, match=message) as info:
        read_csv_log(root)
    assert f"{root / name}:{line}:" in str(info.value)


def test_csv_bad_id_in_rows_out_of_order_names_its_own_line(tmp_path: Path) -> None:
    # the rows are sorted by time before the ids are checked: the message named line 1 (the
    # line of the first row in the file, not of the bad row)
    root = _csv_log(tmp_path / "log", **{"observations.csv": "0.3,0,2,0\n0.1,1.5,2,0\n"})
    with pytest.raises(ValueError, match="landmark id must be an integer") as info:
        read_csv_log(root)
    assert f"{root / 'observations.csv'}:2:" in str(info.value)


@pytest.mark.parametrize("name", ["groundtruth.csv", "landmarks.csv"])
def test_csv_optional_file_that_is_a_directory_is_an_error(tmp_path: Path, name: str) -> None:
    root = _csv_log(tmp_path / "log", **{name: None})
    (root / name).mkdir()  # was silently treated as "no ground truth" / "no landmark map"
    with pytest.raises(FileNotFoundError, match="is a directory, not a file"):
        read_csv_log(root)


def test_csv_optional_file_named_in_the_wrong_case_is_an_error(tmp_path: Path) -> None:
    root = _csv_log(tmp_path / "log", **{"groundtruth.csv": None})
    (root / "GroundTruth.csv").write_text(CSV["groundtruth.csv"])  # was silently ignored
    with pytest.raises(ValueError, match=r"GroundTruth\.csv: the file must be named groundtruth"):
        read_csv_log(root)


def test_csv_rows_reordered_by_the_sort_are_counted(tmp_path: Path) -> None:
    odo = "0.0,1,0\n0.2,1,0\n0.1,1,0\n0.3,1,0\n0.4,0,0\n"  # two rows swapped
    obs = "0.35,1,4.0,0.0\n0.05,0,2.0,-0.2\n0.15,2,3.0,0.1\n"  # the last row first
    log = read_csv_log(_csv_log(tmp_path / "log", **{"odometry.csv": odo, "observations.csv": obs}))
    assert log.meta["rows_reordered"] == {
        "odometry.csv": 2,
        "observations.csv": 3,
        "groundtruth.csv": 0,
    }
    np.testing.assert_array_equal(log.odometry.rows[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4])


def test_csv_error_messages_quote_a_bounded_excerpt(tmp_path: Path) -> None:
    huge = "0,1,0\n" + "1" * 1_000_000 + "\n0.4,0,0\n"  # a damaged file: one endless line
    root = _csv_log(tmp_path / "log", **{"odometry.csv": huge})
    with pytest.raises(ValueError, match="expected 3 columns, found 1") as info:
        read_csv_log(root)
    assert f"{root / 'odometry.csv'}:2:" in str(info.value)
    assert len(str(info.value)) < 400  # was the whole megabyte


# --- timing ------------------------------------------------------------------------------------


def test_a_time_typo_is_an_error_not_billions_of_gap_steps(tmp_path: Path) -> None:
    # one odometry time off by 300 orders of magnitude: the gap cut cast 1e301 sub-steps to an
    # integer (garbage) and silently kept one step of 1e300 s
    odo = "0,1,0\n0.1,1,0\n0.2,1,0\n1e300,0,0\n"
    root = _csv_log(tmp_path / "log", **{"odometry.csv": odo, "groundtruth.csv": None})
    log = clean_log(read_csv_log(root))
    with pytest.raises(ValueError, match=r"timing gap of 1e\+300 s .* more than MAX_STEPS") as info:
        log_to_trace(log)
    assert f"{root / 'odometry.csv'}:3:" in str(info.value)
    assert len(log_to_trace(log, gap_factor=None, assign="interval")) == 3  # the way out
    # cut at its three sightings, the long step stays one step of 1e300 s in pieces
    assert len(log_to_trace(log, gap_factor=None)) == 6


def test_a_time_step_that_overflows_names_the_row(tmp_path: Path) -> None:
    odo = "-1e308,1,0\n1e308,0,0\n"  # the difference is inf: was "dt must be positive" (no file)
    root = _csv_log(tmp_path / "log", **{"odometry.csv": odo, "groundtruth.csv": None})
    with pytest.raises(ValueError, match="is not a finite number of seconds") as info:
        log_to_trace(clean_log(read_csv_log(root)))
    assert f"{root / 'odometry.csv'}:2:" in str(info.value)


# --- MRCLAM -------------------------------------------------------------------------------------


def test_mrclam_value_numpy_rejects_is_located(tmp_path: Path) -> None:
    # loadtxt refuses "1_0", the line scan (float()) accepted it: numpy's own message came out,
    # with neither the file nor the line
    root = make_dataset(tmp_path / "d", odometry=["10.0 0.5 0.1", "10.1 1_0 0", "10.6 0 0"])
    with pytest.raises(ValueError, match="column 2 is not a number: '1_0'") as info:
        load_mrclam(root)
    assert f"{root / 'Robot1_Odometry.dat'}:6:" in str(info.value)


def test_mrclam_old_mac_line_endings_are_an_error_not_an_index_error(tmp_path: Path) -> None:
    # loadtxt splits lines at a lone \r, the file:line scan did not: listing the rejected row
    # (|v| = 99 m/s) raised IndexError
    root = make_dataset(tmp_path / "d")
    odo = root / "Robot1_Odometry.dat"
    odo.write_bytes(odo.read_bytes().replace(b"\t1.5\t", b"\t99\t").replace(b"\n", b"\r"))
    with pytest.raises(ValueError, match="carriage return") as info:
        load_mrclam(root)
    assert f"{odo}:1:" in str(info.value)


def test_mrclam_stray_carriage_return_mid_file_is_located(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "d")
    odo = root / "Robot1_Odometry.dat"
    row = b"10.100 \t 1.0 \t 0.20"
    text = odo.read_bytes().replace(row + b"\n", row + b"\r10.2 1 0\n")
    odo.write_bytes(text.replace(b"\t1.5\t", b"\t99\t"))
    with pytest.raises(ValueError, match="carriage return") as info:
        load_mrclam(root)  # the rejected row was listed at line 10 (it is on line 8)
    assert f"{odo}:6:" in str(info.value)


def test_mrclam_barcode_beyond_int64_is_an_error(tmp_path: Path) -> None:
    # was counted as the unknown barcode -9223372036854775808
    root = make_dataset(tmp_path / "d", measurements=["10.05 1e20 1.0 0.0"])
    with pytest.raises(ValueError, match=r"barcode # is not a plausible integer: 1e\+20") as info:
        load_mrclam(root)
    assert f"{root / 'Robot1_Measurement.dat'}:5:" in str(info.value)


def test_mrclam_directory_in_place_of_a_file_says_so(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "d")
    (root / "Robot1_Groundtruth.dat").unlink()
    (root / "Robot1_Groundtruth.dat").mkdir()  # was "no such file"
    with pytest.raises(FileNotFoundError, match=r"Robot1_Groundtruth\.dat: is a directory"):
        load_mrclam(root)


def test_mrclam_byte_order_mark_loads_like_without(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "d")
    plain = load_mrclam(root)
    for name in ("Robot1_Odometry.dat", "Barcodes.dat"):
        (root / name).write_bytes(BOM + (root / name).read_bytes())
    assert trace_fingerprint(load_mrclam(root)) == trace_fingerprint(plain)
    # and the line numbers still point at the right rows
    meas = root / "Robot1_Measurement.dat"
    meas.write_bytes(BOM + meas.read_bytes().replace(b"10.250\t 25 \t 6.0", b"10.250\t 25 \t -6"))
    assert f"{meas}:10:" in clean_log(read_log(root)).meta["rejected_rows"][0]


@needs_dataset7
def test_dataset7_with_a_byte_order_mark_gives_the_identical_trace(tmp_path: Path) -> None:
    data = tmp_path / "MRCLAM_Dataset7"
    data.mkdir()
    for name in ("Barcodes.dat", "Landmark_Groundtruth.dat", "Robot1_Groundtruth.dat"):
        shutil.copy(DATASET7 / name, data / name)
    for name in ("Robot1_Odometry.dat", "Robot1_Measurement.dat"):
        (data / name).write_bytes(BOM + (DATASET7 / name).read_bytes())
    a, b = load_mrclam(DATASET7, robot=1), load_mrclam(data, robot=1)
    assert trace_fingerprint(a) == trace_fingerprint(b)
    keys = ("sightings_total", "sightings_kept", "odometry_repeated_times", "timing_gaps")
    assert {k: a.meta[k] for k in keys} == {k: b.meta[k] for k in keys}


# --- TUM ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("rows", "line", "message"),
    [
        ("1 0 0 0 0 0 0 1\n2 1 1 0 0 0 0 0\n", 3, "has norm 0, not 1"),  # was yaw 0
        ("1 0 0 0 0 0 0 1\n2 1 1 0 0 0 0.5 0.5\n", 3, "has norm 0.707107"),  # was 45 deg, not 90
        ("1 0 0 0 0 0 0 1\n1 1 1 0 0 0 0 1\n", 3, "timestamp 1.0 does not increase"),
        ("2 0 0 0 0 0 0 1\n1 1 1 0 0 0 0 1\n", 3, "timestamp 1.0 does not increase"),
        ("1 0 0 0 0 0 0 1\n2 1_0 0 0 0 0 0 1\n", 3, "column 2 is not a number"),  # numpy's text
    ],
)
def test_read_tum_rejects_malformed_rows_with_file_and_line(
    tmp_path: Path, rows: str, line: int, message: str
) -> None:
    path = tmp_path / "t.tum"
    path.write_text("# timestamp tx ty tz qx qy qz qw\n" + rows)
    with pytest.raises(ValueError, match=message) as info:
        read_tum(path)
    assert f"{path}:{line}:" in str(info.value)


def test_write_tum_never_writes_two_equal_timestamps(tmp_path: Path) -> None:
    # steps shorter than a microsecond were all written as the same "%.6f" timestamp
    times = 1_248_446_188.323 + np.array([0.0, 3e-7, 6e-7, 0.01])
    poses = np.array([[1.0, 2.0, 0.3], [1.1, 2.0, 3.0], [-3.0, 1e3, -3.0], [0.0, 0.0, 0.0]])
    write_tum(tmp_path / "t.tum", times, poses)
    back, p = read_tum(tmp_path / "t.tum")
    assert (np.diff(back) > 0).all()
    np.testing.assert_array_equal(back, times)
    np.testing.assert_allclose(p, poses, atol=1e-11)
    with pytest.raises(ValueError, match="times must increase strictly"):
        write_tum(tmp_path / "u.tum", np.array([1.0, 1.0]), np.zeros((2, 3)))


def test_ground_truth_beyond_any_plausible_coordinate_or_heading_is_rejected_and_counted(
    tmp_path: Path,
) -> None:
    """Without landmarks.csv there is no arena to check against: a ground-truth row at 1e300 m,
    or with a heading of 1e300 rad (which no wrap can make sense of), was accepted."""
    gt = "t,x,y,theta\n-0.1,0,0,0\n0.2,1e300,0,0\n0.3,0.2,0,1e300\n0.5,0.5,0,0\n"
    root = _csv_log(tmp_path / "log", **{"groundtruth.csv": gt, "landmarks.csv": None})
    log = clean_log(read_csv_log(root))
    assert log.meta["rejected"]["groundtruth_coordinate"] == 1
    assert log.meta["rejected"]["groundtruth_heading"] == 1
    listed = " ".join(str(r) for r in log.meta["rejected_rows"])
    assert "groundtruth.csv:3" in listed and "groundtruth.csv:4" in listed
    assert log.groundtruth is not None and len(log.groundtruth) == 2
    unwrapped = "t,x,y,theta\n-0.1,0,0,0\n0.5,0.5,0,40.0\n"  # an unwrapped heading is kept
    root2 = _csv_log(tmp_path / "log2", **{"groundtruth.csv": unwrapped, "landmarks.csv": None})
    assert clean_log(read_csv_log(root2)).meta["rejected_total"] == 0
