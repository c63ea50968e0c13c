"""Per-run records on disk, written atomically: ``DIR/runs/<config-hash>/<run-key>.npz``.

A record is a flat mapping of names to numpy arrays (scalars as 0-d arrays). :meth:`RunStore.save`
writes it to a temporary file in the same folder, flushes and fsyncs it, then renames it into
place with :func:`os.replace` — so a record file either exists complete or not at all, even if
the process is killed with SIGKILL midway (or the disk fills: the temporary is removed and the
error propagates). The folder also holds ``config.json``, the configuration that produced it.

Records prove themselves (:mod:`grr_env.study.records`): :meth:`RunStore.load_checked` reads a
record and checks it against the key its file name and configuration give; a record that cannot
be read or fails the check is named on stderr (one line: file and reason), moved to
``runs/<hash>/rejected/`` and reported as absent, so the study recomputes it — it is never used.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env.study.config import StudyConfig
from grr_env.study.records import RecordKey, check

Record = dict[str, NDArray[Any]]

#: Sub-folder of ``runs/<hash>/`` holding the records that failed their check.
REJECTED_DIR = "rejected"


def _stderr_line(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


_TMP_RE = re.compile(r"^\.(?P<stem>.+)\.(?P<pid>\d+)\.tmp\.npz$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunStore:
    """The record folder of one configuration hash under ``out_dir``."""

    def __init__(self, out_dir: str | Path, config: StudyConfig) -> None:
        self.out_dir = Path(out_dir)
        self.config_hash = config.config_hash()
        self.particles = int(config.particles)
        self.dir = self.out_dir / "runs" / self.config_hash
        self.dir.mkdir(parents=True, exist_ok=True)
        self._write_config(config)
        self._clean_stale_temporaries()

    def _write_config(self, config: StudyConfig) -> None:
        path = self.dir / "config.json"
        if path.exists():
            return
        data = {"config_hash": self.config_hash, "key": config.key_dict(), **config.to_dict()}
        _atomic_write_bytes(path, json.dumps(data, indent=2, sort_keys=True).encode())

    def _clean_stale_temporaries(self) -> None:
        """Remove temporaries left by killed writers (never those of a live process)."""
        for p in self.dir.iterdir():
            m = _TMP_RE.match(p.name)
            if m and not _pid_alive(int(m.group("pid"))):
                p.unlink(missing_ok=True)

    def path(self, key: str) -> Path:
        """Record path of ``key``."""
        if not key or "/" in key or key.startswith("."):
            raise ValueError(f"invalid run key {key!r}")
        return self.dir / f"{key}.npz"

    def done(self, key: str) -> bool:
        """Whether ``key``'s record is on disk."""
        return self.path(key).exists()

    def pending(self, keys: Iterable[str]) -> list[str]:
        """The keys without a record."""
        return [k for k in keys if not self.done(k)]

    def save(self, key: str, record: Mapping[str, Any]) -> Path:
        """Write ``record`` atomically (temp file, fsync, :func:`os.replace`)."""
        final = self.path(key)
        tmp = self.dir / f".{key}.{os.getpid()}.tmp.npz"
        arrays = {k: np.asarray(v) for k, v in record.items()}
        try:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, allow_pickle=False, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except OSError as exc:  # full or read-only disk: name the record, leave nothing
            raise OSError(exc.errno, f"cannot write record: {exc.strerror}", str(final)) from exc
        finally:
            tmp.unlink(missing_ok=True)
        _fsync_dir(self.dir)
        return final

    def load(self, key: str) -> Record:
        """Read ``key``'s record as it is on disk, unchecked (``FileNotFoundError`` if it is not
        finished); the study reads through :meth:`load_checked`."""
        path = self.path(key)
        with np.load(path, allow_pickle=False) as z:
            return {k: np.array(z[k]) for k in z.files}

    def load_checked(
        self,
        key: str,
        expected: RecordKey,
        warn: Callable[[str], None] = _stderr_line,
    ) -> Record | None:
        """``key``'s record if it is on disk and sound, else ``None``.

        A record that cannot be read (truncated, empty, not a zip) or fails
        :func:`grr_env.study.records.check` against ``expected`` is moved to
        ``rejected/`` and named through ``warn`` (one line: file and reason).
        """
        path = self.path(key)
        if not path.exists():
            return None
        try:
            rec = self.load(key)
        except Exception as exc:  # any read failure means "damaged"
            reason = (
                f"unreadable ({type(exc).__name__}: {exc})"
                if str(exc)
                else (f"unreadable ({type(exc).__name__})")
            )
        else:
            why = check(rec, expected, n_particles=self.particles)
            if why is None:
                return rec
            reason = why
        rel = os.path.relpath(path, self.out_dir)
        try:
            moved = self.reject(key)
        except FileNotFoundError:  # another process reading this folder moved it first
            warn(f"grr-slam: rejected record {rel}: {reason}; recomputing")
            return None
        warn(
            f"grr-slam: rejected record {rel}: {reason}; moved to "
            f"{os.path.relpath(moved, self.out_dir)}, recomputing"
        )
        return None

    def reject(self, key: str) -> Path:
        """Move ``key``'s record into ``rejected/`` (a numbered name if one is there already)."""
        src = self.path(key)
        folder = self.dir / REJECTED_DIR
        folder.mkdir(exist_ok=True)
        dest = folder / src.name
        k = 1
        while dest.exists():
            dest = folder / f"{src.name}.{k}"
            k += 1
        os.replace(src, dest)
        return dest


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:  # a full disk leaves no partial temporary behind
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically (temp file in the same folder, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(p, text.encode())
