"""Integrity of the study harness (issue 10): records that prove themselves, output folders that
cannot mix studies, one-line errors for bad paths, lazy tasks, no orphaned workers, warm-up
before timing, and the newcomer's CLI edges.

Same small room world as ``tests/test_study.py`` (10 particles, at most 30 steps per run).
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import grr_env.cli
from grr_env.study import StudyConfig, compare, run_study
from grr_env.study import store as store_mod
from grr_env.study.aggregate import Analysis
from grr_env.study.executors import execute
from grr_env.study.outputs import MANIFEST, OutputConflict, claim, publish
from grr_env.study.records import SCHEMA_VERSION, check, stamp
from grr_env.study.runner import TIMING_KEYS, SeedTask, iter_pending_tasks, load_study, run_seed
from grr_env.study.runner import warm_up as real_warm_up
from grr_env.study.store import RunStore
from tests.conftest import Cli
from tests.test_study import _cli_args, _config

ROOT = Path(__file__).resolve().parents[1]
FAST = Analysis(n_boot=300)



def _run_dir(out: Path, cfg: StudyConfig) -> Path:
    return out / "runs" / cfg.config_hash()


def _rewrite(path: Path, change: Callable[[dict[str, Any]], None]) -> None:
    with np.load(path, allow_pickle=False) as z:
        rec = {k: np.array(z[k]) for k in z.files}
    change(rec)
    with open(path, "wb") as fh:
        np.savez(fh, **rec)


def _all_nan(rec: dict[str, Any]) -> None:
    for k, v in rec.items():
        if v.dtype.kind in "fiu":
            rec[k] = np.full(v.shape, np.nan)


# --------------------------------------------------------------------------- records

GRR3 = "fastslam2__grr-default__r0003.npz"
GRR0 = "fastslam2__grr-default__r0000.npz"


def _damage(kind: str, d: Path) -> None:
    target = d / GRR3
    if kind == "swap":  # the reproduction of row 1
        shutil.copyfile(d / GRR0, target)
    elif kind == "truncate":
        os.truncate(target, 1000)
    elif kind == "empty":
        target.write_bytes(b"")
    elif kind == "nan":
        _rewrite(target, lambda r: r["pose_error"].__setitem__(7, np.nan))
    elif kind == "all_nan":
        _rewrite(target, _all_nan)
    elif kind == "missing_key":
        _rewrite(target, lambda r: r.pop("key_run_index"))
    elif kind == "old_record":  # written before records carried their key
        _rewrite(target, lambda r: [r.pop(k) for k in ("schema_version", "key_filter")])
    elif kind == "short_added_array":  # a per-step array someone added, one step short
        _rewrite(target, lambda r: r.__setitem__("diag_new", np.zeros(29)))
    elif kind == "wrong_particles":
        _rewrite(target, lambda r: r.__setitem__("ancestors", r["ancestors"][:, :5]))
    else:  # pragma: no cover
        raise AssertionError(kind)


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("swap", "key_run_index is 0, the file name and configuration give 3"),
        ("truncate", "unreadable"),
        ("empty", "unreadable"),
        ("nan", "pose_error is non-finite at step 7"),
        ("all_nan", "is nan"),
        ("missing_key", "missing key_run_index"),
        ("old_record", "missing schema_version, key_filter"),
        ("short_added_array", "diag_new has 29 steps, the record 30"),
        ("wrong_particles", "ancestors has shape (30, 5)"),
    ],
)
def test_a_damaged_record_is_named_rejected_and_recomputed(
    world_path: str,
    clean_study: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    kind: str,
    reason: str,
) -> None:
    cfg = _config(world_path)
    out = tmp_path / "d"
    shutil.copytree(clean_study, out)
    d = _run_dir(out, cfg)
    _damage(kind, d)
    capsys.readouterr()
    res = run_study(cfg, out, workers=1, progress=False)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "rejected" in ln]
    assert len(lines) == 1, err
    assert GRR3 in lines[0] and reason in lines[0], lines[0]
    assert res.n_run_now == 1  # only the damaged run was recomputed
    assert (d / "rejected" / GRR3).exists()
    # the recomputed record is the clean one, bit for bit (wall-clock keys aside)
    clean = load_study(cfg, clean_study).runs("fastslam2", "grr")[3]
    got = res.runs("fastslam2", "grr")[3]
    assert set(got) == set(clean)
    for k in set(clean) - set(TIMING_KEYS):
        np.testing.assert_array_equal(got[k], clean[k], err_msg=k)
    # and now it is accepted silently
    assert run_study(cfg, out, workers=1, progress=False).n_run_now == 0
    assert "rejected" not in capsys.readouterr().err


def test_load_study_never_uses_a_damaged_record(
    world_path: str, clean_study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(world_path)
    out = tmp_path / "d"
    shutil.copytree(clean_study, out)
    _damage("swap", _run_dir(out, cfg))
    with pytest.raises(FileNotFoundError, match=r"r0003 .* not finished"):
        load_study(cfg, out)
    assert "rejected record" in capsys.readouterr().err
    # a second damaged copy goes beside the first in rejected/
    shutil.copyfile(_run_dir(out, cfg) / GRR0, _run_dir(out, cfg) / GRR3)
    with pytest.raises(FileNotFoundError):
        load_study(cfg, out)
    assert sorted(p.name for p in (_run_dir(out, cfg) / "rejected").iterdir()) == [
        GRR3,
        GRR3 + ".1",
    ]


def test_records_carry_their_key_and_lengths(world_path: str, clean_study: Path) -> None:
    cfg = _config(world_path)
    rec = RunStore(clean_study, cfg).load("fastslam2__rsr-default__r0002")
    assert int(rec["schema_version"]) == SCHEMA_VERSION
    assert str(rec["key_config_hash"]) == cfg.config_hash()
    assert (str(rec["key_filter"]), str(rec["key_resampler"])) == ("fastslam2", "rsr")
    assert str(rec["key_params"]) == "default" and int(rec["key_run_index"]) == 2
    assert (int(rec["n_steps"]), int(rec["n_particles"]), int(rec["n_landmarks"])) == (30, 10, 16)
    # another resampler parameter set is another key
    tuned = dataclasses.replace(cfg, resampler_params={"grr": {"evenness": 0.2}})
    key = tuned.record_key("fastslam2", "grr", 2)
    grr = RunStore(clean_study, cfg).load("fastslam2__grr-default__r0002")
    why = check(grr, key, n_particles=10)
    assert why is not None and "key_params is 'default'" in why


def test_a_fresh_record_that_contradicts_itself_is_never_written(world_path: str) -> None:
    cfg = _config(world_path)
    task = SeedTask(cfg, 0, (("fastslam2", "rsr", cfg.run_key("fastslam2", "rsr", 0)),))
    [(_, rec)] = run_seed(task)
    rec["diag_broken"] = np.zeros(3)  # a per-step array of the wrong length
    with pytest.raises(ValueError, match="diag_broken has 3 steps"):
        stamp(rec, cfg.record_key("fastslam2", "rsr", 0))
    rec["final_diag"] = rec.pop("diag_broken")  # not per-step by its name: fine
    assert int(stamp(rec, cfg.record_key("fastslam2", "rsr", 0))["n_steps"]) == 30


# --------------------------------------------------------------------------- output folders


def test_an_output_folder_cannot_mix_studies(
    world_path: str, tmp_path: Path, cli: Cli, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    a = _config(world_path, runs=2, max_steps=12)
    compare(a, out, analysis=FAST, workers=1, plots=True)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs and json.loads((out / MANIFEST).read_text())["config_hash"] == a.config_hash()
    # another configuration (seed 5) into the same folder: refused, naming both
    args = [*_cli_args(world_path, out, runs=2), "--max-steps", "12", "--seed", "5"]
    b = _config(world_path, runs=2, max_steps=12, seed=5)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        cli(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert a.config_hash() in err and b.config_hash() in err and "--overwrite" in err
    assert "seed 0" in err and "seed 5" in err
    assert not _run_dir(out, b).exists()  # refused before any run
    # with --overwrite: the old summary and every old figure are gone (the new one has none)
    assert cli([*args, "--overwrite"]) == 0
    assert "compare: 2 paired runs (4 filter runs, 4 new)" in capsys.readouterr().out
    assert sorted(p.name for p in out.glob("*.png")) == []
    assert f"`{b.config_hash()}`" in (out / "summary.md").read_text()
    assert json.loads((out / MANIFEST).read_text())["config_hash"] == b.config_hash()
    assert _run_dir(out, a).is_dir()  # a's records stay, under their own hash
    # the same configuration again (resume, or more runs) is not a conflict
    assert cli([*_cli_args(world_path, out, runs=3), "--max-steps", "12", "--seed", "5"]) == 0


def test_publish_removes_outputs_not_written_again(world_path: str, tmp_path: Path) -> None:
    cfg = _config(world_path)
    for name in ("summary.md", "summary.csv", "nees.png", "pose_error.png"):
        (tmp_path / name).write_text("x")
    publish(tmp_path, "compare", cfg, ["summary.md", "summary.csv", "nees.png", "pose_error.png"])
    (tmp_path / "mine.txt").write_text("not an output")
    publish(tmp_path, "compare", cfg, ["summary.md", "summary.csv"])  # e.g. with --no-plots
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [MANIFEST, "mine.txt", "summary.csv", "summary.md"]
    )
    claim(tmp_path, "compare", cfg, overwrite=False)  # same configuration: fine
    with pytest.raises(OutputConflict, match="sweep's configuration"):
        claim(tmp_path, "sweep", cfg, overwrite=False)


def test_a_folder_from_before_manifests_is_recognised(world_path: str, tmp_path: Path) -> None:
    cfg = _config(world_path)
    (tmp_path / "summary.md").write_text("configuration hash `0123456789ab`.\n")
    (tmp_path / "old.png").write_bytes(b"png")
    with pytest.raises(OutputConflict, match="0123456789ab"):
        claim(tmp_path, "compare", cfg, overwrite=False)
    claim(tmp_path, "compare", cfg, overwrite=True)
    assert not (tmp_path / "summary.md").exists() and not (tmp_path / "old.png").exists()


# --------------------------------------------------------------------------- bad paths


def _one_line_error(capsys: pytest.CaptureFixture[str], exc: pytest.ExceptionInfo[Any]) -> str:
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def test_out_is_a_file(
    world_path: str, tmp_path: Path, cli: Cli, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "README.md"
    f.write_text("keep me")
    for out in (f, f / "sub"):
        with pytest.raises(SystemExit) as exc:
            cli(_cli_args(world_path, out, runs=1))
        assert "is a file, not a folder" in _one_line_error(capsys, exc)
    assert f.read_text() == "keep me"


def test_read_only_out(
    world_path: str,
    tmp_path: Path,
    cli: Cli,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def read_only(self: Path, *a: Any, **k: Any) -> None:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)  # root ignores chmod: simulate EROFS
    with pytest.raises(SystemExit) as exc:
        cli(_cli_args(world_path, tmp_path / "ro", runs=1))
    err = _one_line_error(capsys, exc)
    assert "Read-only file system" in err and "ro" in err


def test_full_disk_exits_2_and_leaves_no_partial_record(
    world_path: str,
    tmp_path: Path,
    cli: Cli,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = np.savez_compressed

    def full_disk(fh: Any, *args: Any, **kw: Any) -> None:
        if fh.tell() == 0 and (Path(fh.name).name.startswith(".fastslam2__grr")):
            fh.write(b"PK\x03\x04 partial")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), fh.name)
        real(fh, *args, **kw)

    monkeypatch.setattr(store_mod.np, "savez_compressed", full_disk)
    out = tmp_path / "full"
    with pytest.raises(SystemExit) as exc:
        cli([*_cli_args(world_path, out, runs=2), "--workers", "1", "--no-progress"])
    assert "No space left on device" in _one_line_error(capsys, exc)
    d = _run_dir(out, _config(world_path, runs=2))
    names = sorted(p.name for p in d.iterdir())
    assert all(not n.startswith(".") for n in names), names  # no temporary left
    assert not any("grr" in n for n in names)  # no partial record
    assert not (out / "summary.csv").exists()


# --------------------------------------------------------------------------- memory, orphans


def test_tasks_are_generated_lazily_for_any_run_count(world_path: str, tmp_path: Path) -> None:
    cfg = _config(world_path, runs=10**9)
    assert cfg.n_filter_runs == 2 * 10**9
    store = RunStore(tmp_path, cfg)
    tracemalloc.start()
    try:
        tasks = iter_pending_tasks(cfg, store)
        assert isinstance(tasks, Iterator)
        first = list(itertools.islice(tasks, 3))
        keys = list(itertools.islice(cfg.iter_run_keys(), 5))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert [t.run_index for t in first] == [0, 1, 2]
    assert [len(t.combos) for t in first] == [2, 2, 2]
    assert keys[-1][:3] == (2, "fastslam2", "rsr")
    assert peak < 5_000_000  # bytes: nothing proportional to 10**9 runs


class _Counter:
    def __init__(self) -> None:
        self.n = 0

    def __iter__(self) -> Iterator[int]:
        for i in itertools.count():
            self.n += 1
            yield i


@pytest.mark.parametrize("workers", [1, 2])
def test_executors_keep_a_bounded_window_in_flight(workers: int) -> None:
    src = _Counter()
    results = execute(abs, iter(src), workers=workers, window=4)
    got = list(itertools.islice(results, 6))
    results.close()  # type: ignore[attr-defined]
    assert len(set(got)) == 6 and set(got) <= set(range(src.n))
    assert src.n <= 6 + 2 * 4  # an infinite task stream: only about the window was drawn


KILL_SCRIPT = """
import sys
import grr_env.cli as cli
cli.BUILTIN_COMMANDS = ("grr_env.study.cli",)
sys.exit(cli.main(sys.argv[1:]))
"""


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_exit_when_the_parent_is_killed(world_path: str, tmp_path: Path) -> None:
    args = [*_cli_args(world_path, tmp_path / "k", runs=400), "--workers", "2"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 90
        kids: list[int] = []
        while time.monotonic() < deadline and proc.poll() is None:
            kids = _children(proc.pid)  # 2 workers + the resource tracker
            if len(kids) >= 3:
                break
            time.sleep(0.1)
        assert proc.poll() is None and len(kids) >= 3, kids
        time.sleep(1.0)
        kids = _children(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.2)
    left = [k for k in kids if _alive(k)]
    for k in left:  # do not leave them behind even when the test fails
        os.kill(k, signal.SIGKILL)
    assert left == [], "processes still alive 10 s after the parent's SIGKILL"


# --------------------------------------------------------------------------- honest timing

LOG_ENV = "GRR_SLAM_TEST_EVENT_LOG"


def _log(event: str) -> None:
    with open(os.environ[LOG_ENV], "a") as fh:
        fh.write(f"{event} {os.getpid()} {time.monotonic_ns()}\n")


def logging_warm(config: StudyConfig) -> None:
    _log("warm")


def logging_task(task: SeedTask) -> list[Any]:
    """Logs and returns no record (the ordering is under test, not the runs)."""
    _log("task")
    return []


@pytest.mark.parametrize("workers", [1, 2])
def test_each_worker_warms_up_before_its_first_run(
    world_path: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, workers: int
) -> None:
    log = tmp_path / "events.txt"
    monkeypatch.setenv(LOG_ENV, str(log))
    cfg = _config(world_path, runs=4, max_steps=10)
    with pytest.raises(FileNotFoundError):  # the logging task writes no records
        run_study(
            cfg,
            tmp_path / "o",
            workers=workers,
            progress=False,
            task_fn=logging_task,
            warm=logging_warm,
        )
    events = [ln.split() for ln in log.read_text().splitlines()]
    pids = {pid for _, pid, _ in events}
    assert len([e for e in events if e[0] == "task"]) == 4
    for pid in pids:
        mine = [e[0] for e in events if e[1] == pid]
        assert mine[0] == "warm" and mine.count("warm") == 1, mine
    if workers == 1:
        assert pids == {str(os.getpid())}


def test_default_warm_up_is_the_study_warm_up() -> None:
    import inspect

    assert inspect.signature(run_study).parameters["warm"].default is real_warm_up


WARM_SCRIPT = """
import json, sys
import numpy as np
from grr_env.study.config import StudyConfig
from grr_env.study.runner import replay, simulate_trace, warm_up, run_seeds

def signatures():
    out = {}
    for name, mod in list(sys.modules.items()):
        if not name.startswith(("filters", "grr_env")):
            continue
        for attr, obj in list(vars(mod).items()):
            sigs = getattr(obj, "signatures", None)
            if isinstance(sigs, list) and hasattr(obj, "py_func"):
                out[f"{name}.{attr}"] = len(sigs)
    return out

cfg = StudyConfig(world=sys.argv[1], route="loop", particles=10, runs=2,
                  filters=("fastslam1", "fastslam2"), resamplers=("rsr", "grr"))
warm_up(cfg)
before = signatures()
trace = simulate_trace(cfg, 1)
_, seed = run_seeds(cfg.seed, 1)
for f, r in cfg.combos():
    replay(trace, cfg, f, r, seed, keep_frame=True)
after = signatures()
print(json.dumps({"before": before, "after": after}))
"""


def test_after_warm_up_a_whole_run_compiles_nothing(world_path: str) -> None:
    """Deterministic check of the mechanism: no numba kernel gains a compiled signature
    during a whole run after :func:`warm_up` (so none compiles inside a timed step)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", WARM_SCRIPT, world_path],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    data = json.loads(res.stdout.strip().splitlines()[-1])
    before, after = data["before"], data["after"]
    assert sum(before.values()) > 0  # the warm-up did compile kernels
    grown = {k: (before.get(k, 0), v) for k, v in after.items() if v > before.get(k, 0)}
    assert grown == {}


# --------------------------------------------------------------------------- newcomer edges


def test_progress_lines_when_stderr_is_not_a_terminal(
    world_path: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(world_path, runs=4, max_steps=10)
    run_study(cfg, tmp_path / "a", workers=1)  # progress=None; capsys is not a terminal
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("compare: 8 filter runs (4 x 2 filter/resampler pairs) in ")
    lines = [ln for ln in err if "filter runs done" in ln]
    done = [int(ln.split()[1].split("/")[0]) for ln in lines]
    assert 1 <= len(lines) <= 10 and done == sorted(done) and len(set(done)) == len(done)
    assert lines[-1] == "compare: 8/8 filter runs done (100%)"
    run_study(cfg, tmp_path / "b", workers=1, progress=False)
    assert "filter runs" not in capsys.readouterr().err


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def test_help_texts_state_each_default_once_and_readably() -> None:
    subs = _subparsers(grr_env.cli.build_parser())
    assert {"compare", "replay"} <= set(subs)
    for name, p in subs.items():
        text = p.format_help()
        assert "(default: None)" not in text, name
        assert "('" not in text and "(default: False)" not in text, name
        fmt = p._get_formatter()
        for a in p._actions:
            if a.help:
                shown = fmt._expand_help(a)  # the help text as printed
                added = shown.count("(default:") - a.help.count("(default:")
                assert added in (0, 1), (name, a.option_strings, shown)
                if added:  # a default stated by the formatter, never beside the text's own
                    assert "default" not in a.help.lower(), (name, a.option_strings, shown)
    help_text = " ".join(subs["compare"].format_help().split())
    assert "comma-separated (default: fastslam2)" in help_text
    assert "(default: rsr,grr)" in help_text
    assert "default 50, --quick 10" in help_text and "default 50 (default" not in help_text


def test_every_option_of_the_grr_env_commands_has_help() -> None:
    subs = _subparsers(grr_env.cli.build_parser())
    for name in ("compare", "replay"):
        for a in subs[name]._actions:
            assert a.help, (name, a.option_strings or a.dest)


def test_the_agents_options_have_help() -> None:
    pytest.importorskip("agents.cli")
    subs = _subparsers(grr_env.cli.build_parser())
    if "train" not in subs:
        pytest.skip("the agents commands are not installed as a grr_slam.commands entry point")
    for name in ("train", "evaluate"):
        for a in subs[name]._actions:  # every option and positional, --help's own included
            assert a.help, (name, a.option_strings or a.dest)


def test_unknown_names_say_valid() -> None:
    import filters

    with pytest.raises(ValueError, match="unknown resampler 'nope'; valid: ") as exc:
        filters.get_resampler("nope")
    assert "available" not in str(exc.value)


def test_pyproject_license_is_an_spdx_string() -> None:
    import tomllib

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert data["project"]["license"] == "MIT"
    req = [r for r in data["build-system"]["requires"] if r.startswith("setuptools")]
    assert req == ["setuptools>=77"]  # the first setuptools that reads SPDX license strings
