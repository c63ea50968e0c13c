"""One output folder, one study: the folder's manifest and the guard against mixing studies.

``compare`` and ``--sweep`` write their summary and figures into ``--out`` beside the records
(``runs/<hash>/``, which never mix: they are keyed by configuration hash). The summary and the
figures are not keyed, so a folder records whose they are in ``outputs.json``::

    {"kind": "compare", "config_hash": "…", "description": "world paper, …", "files": [...]}

* :func:`claim` (before a study runs): a folder whose manifest (or, for folders written before
  manifests existed, whose ``summary.md``) names another configuration or another kind of output
  is refused with :class:`OutputConflict` naming both configurations — unless ``overwrite``, in
  which case the old configuration's outputs are removed first (its records stay under their own
  hash). A folder holding the same configuration is reused: that is how a study resumes, or
  grows by runs, filters or resamplers (none of which enter the configuration hash). A damaged
  manifest is refused too; ``overwrite`` sets it aside as ``outputs.json.damaged``.
* :func:`publish` (after the outputs are written): writes the manifest and removes every file
  the previous manifest listed that this study did not write again — so a figure from an
  earlier ``compare`` never sits beside a summary written with ``--no-plots``.
* :func:`lock_out_dir` (around the whole of ``compare`` / ``--sweep``): one process at a time
  writes a folder's outputs. A second ``grr-slam compare`` on the same ``--out`` is refused
  with :class:`OutputBusy` naming the first one's pid (two studies interleaving their summary,
  figures and manifest would leave a folder that mixes them). The lock is an advisory
  ``flock`` on ``DIR/.grr-slam.lock``, released by the kernel when its holder ends in any way
  (SIGKILL included), so an interrupted study never leaves a stale lock behind; temporaries
  of killed writers (``.NAME.PID.tmp``) are removed once the lock is held.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

try:  # POSIX; elsewhere (Windows) a folder's outputs are written unguarded
    import fcntl
except ImportError:  # pragma: no cover - not on the project's CI platform
    fcntl = None  # type: ignore[assignment]

from grr_env.study.config import StudyConfig
from grr_env.study.store import atomic_write_text

MANIFEST = "outputs.json"

_LEGACY_HASH = re.compile(r"configuration hash `([0-9a-f]+)`")


class OutputConflict(ValueError):
    """``--out`` holds another study's outputs."""


class OutputBusy(ValueError):
    """Another process is writing ``--out``'s outputs."""


#: The lock file of an output folder (:func:`lock_out_dir`).
LOCK = ".grr-slam.lock"

#: Folders (resolved paths) whose lock this process holds.
_HELD: set[str] = set()

_TMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp$")


@contextlib.contextmanager
def lock_out_dir(out_dir: str | Path) -> Iterator[Path]:
    """Hold ``out_dir``'s lock for the ``with`` block (module docstring; re-entrant within a
    process). :class:`OutputBusy` if another process holds it."""
    out = check_out_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    key = str(out.resolve())
    if key in _HELD:  # an outer block of this process holds it
        yield out
        return
    if fcntl is None:  # no advisory locks on this platform: run unguarded
        yield out
        return
    path = out / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError as exc:
        try:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        except OSError:
            holder = "unknown"
        os.close(fd)
        raise OutputBusy(
            f"--out {out} is being written by another grr-slam process (pid {holder}); "
            "wait for it to finish or use another --out"
        ) from exc
    except OSError:  # a file system without locks (some network mounts): run unguarded
        os.close(fd)
        fd = -1
    if fd < 0:
        yield out
        return
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD.add(key)
        _remove_stale_temporaries(out)
        yield out
    finally:
        _HELD.discard(key)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _remove_stale_temporaries(out: Path) -> None:
    """Remove the ``.NAME.PID.tmp`` files (:func:`grr_env.study.store.atomic_write_text`,
    the figures) of writers that are gone."""
    for p in out.iterdir():
        m = _TMP_RE.match(p.name)
        if m and p.is_file() and not _pid_alive(int(m.group("pid"))):
            p.unlink(missing_ok=True)


def describe(config: StudyConfig) -> str:
    """A short human description of what the configuration hash covers."""
    parts = [
        f"world {config.world}",
        f"route {config.route}",
        f"seed {config.seed}",
        f"{config.particles} particles",
    ]
    if config.max_steps is not None:
        parts.append(f"max {config.max_steps} steps")
    if config.resample_threshold is not None:
        parts.append(f"resample threshold {config.resample_threshold:g}")
    if config.sim:
        parts.append("sim " + ", ".join(f"{k}={v}" for k, v in sorted(config.sim.items())))
    if config.association != "known":
        parts.append(f"association {config.association}")
    return ", ".join(parts)


def check_out_dir(out_dir: str | Path) -> Path:
    """``out_dir`` as a folder path (``ValueError`` if it exists and is not a folder)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {out}: {parent} is a file, not a folder")
            break
    return out


def read_manifest(out_dir: str | Path) -> dict[str, Any] | None:
    """The folder's manifest (``None``: no study outputs). A folder written before manifests
    existed is read from its ``summary.md``; one whose summary names no configuration gives
    ``config_hash`` ``"unknown"``."""
    out = Path(out_dir)
    path = out / MANIFEST
    if path.exists():
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path} is damaged ({exc}); remove it or pass --overwrite") from exc
        if not isinstance(data, dict):
            raise ValueError(f"{path} is damaged (not a JSON object); pass --overwrite")
        files = data.get("files", [])
        if not (isinstance(files, list) and all(isinstance(f, str) for f in files)):
            raise ValueError(
                f"{path} is damaged ('files' is not a list of names); pass --overwrite"
            )
        return data
    md = out / "summary.md"
    if md.exists():
        m = _LEGACY_HASH.search(md.read_text(errors="replace"))
        figures = sorted(p.name for p in out.glob("*.png"))  # the figures are top-level PNGs
        return {
            "kind": "compare",
            "config_hash": m.group(1) if m else "unknown",
            "description": "written before outputs.json existed",
            "files": ["summary.csv", "summary.md", *figures],
        }
    if (out / "sweep.md").exists():
        return {
            "kind": "sweep",
            "config_hash": "unknown",
            "description": "written before outputs.json existed",
            "files": ["sweep.csv", "sweep.md", "sweep.png", "sweep_feature.png"],
        }
    return None


def claim(out_dir: str | Path, kind: str, config: StudyConfig, *, overwrite: bool) -> None:
    """Make sure ``out_dir`` may take ``kind`` outputs of ``config`` (module docstring)."""
    out = check_out_dir(out_dir)
    try:
        prev = read_manifest(out)
    except ValueError:  # a damaged manifest: refused, unless overwrite (which sets it aside)
        if not overwrite:
            raise
        os.replace(out / MANIFEST, out / f"{MANIFEST}.damaged")
        prev = read_manifest(out)  # what the folder's summary (if any) says
    h = config.config_hash()
    if prev is None or (prev.get("kind") == kind and prev.get("config_hash") == h):
        return
    if not overwrite:
        raise OutputConflict(
            f"--out {out} holds the {prev.get('kind')} outputs of configuration "
            f"{prev.get('config_hash')} ({prev.get('description')}), not of this {kind}'s "
            f"configuration {h} ({describe(config)}); use another --out or pass --overwrite"
        )
    _remove(out, prev.get("files", []))
    (out / MANIFEST).unlink(missing_ok=True)


def publish(out_dir: str | Path, kind: str, config: StudyConfig, files: Sequence[str]) -> None:
    """Record ``files`` (names relative to ``out_dir``) as the folder's outputs; remove those of
    the previous manifest that are not among them."""
    out = Path(out_dir)
    prev = read_manifest(out)
    keep = {str(f) for f in files}
    if prev is not None:
        _remove(out, [f for f in prev.get("files", []) if str(f) not in keep])
    data = {
        "kind": kind,
        "config_hash": config.config_hash(),
        "description": describe(config),
        "files": sorted(keep),
    }
    atomic_write_text(out / MANIFEST, json.dumps(data, indent=2) + "\n")


def _remove(out: Path, names: Sequence[Any]) -> None:
    root = out.resolve()
    for name in names:
        p = (out / str(name)).resolve()
        if p.parent != root and root not in p.parents:  # never outside the folder
            continue
        if p.is_file():
            os.unlink(p)
