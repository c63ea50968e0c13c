"""Per-run records on disk, written atomically: ``DIR/runs/<config-hash>/<run-key>.npz``.

A record is a flat mapping of names to numpy arrays (scalars as 0-d arrays). :meth:`RunStore.save`
writes it to a temporary file in the same folder, flushes and fsyncs it, then renames it into
place with :func:`os.replace` — so a record file either exists complete or not at all, even if
the process is killed with SIGKILL midway. Resuming a study skips the keys whose file exists.
The folder also holds ``config.json``, the configuration that produced it.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env.study.config import StudyConfig

Record = dict[str, NDArray[Any]]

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
        finally:
            tmp.unlink(missing_ok=True)
        _fsync_dir(self.dir)
        return final

    def load(self, key: str) -> Record:
        """Read ``key``'s record (``FileNotFoundError`` if it is not finished)."""
        path = self.path(key)
        with np.load(path, allow_pickle=False) as z:
            return {k: np.array(z[k]) for k in z.files}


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
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write a text file atomically (temp file in the same folder, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(p, text.encode())
