"""Learning curves of a training run: per-episode records and the PNG ``grr-slam train`` writes.

:class:`LearningCurveCallback` records, for every finished training episode (the ``Monitor``'s
``info["episode"]``), the timestep at which it ended, its return, the landmarks in the map at its
end (``n_seen``) and whether it ended on a wall. At the end of training (and every
``every`` rollouts) it writes ``DIR/learning_curve.csv`` and ``DIR/learning_curve.png`` (beside
``DIR/tb``): three panels against timesteps — episode return, landmarks discovered, collision
rate — each episode as a faint dot and a running mean over ``window`` episodes as a line.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.callbacks import BaseCallback

#: Columns of ``learning_curve.csv``.
COLUMNS: tuple[str, ...] = ("timesteps", "return", "landmarks", "collided", "length")

#: File names inside the run directory.
CSV_FILE: str = "learning_curve.csv"
PNG_FILE: str = "learning_curve.png"


def running_mean(values: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """``(n,)`` mean of the last ``min(window, i + 1)`` values at each ``i``."""
    if window < 1:
        raise ValueError(f"window: expected an int >= 1, got {window!r}")
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return v.copy()
    c = np.concatenate([[0.0], np.cumsum(v)])
    i = np.arange(1, v.size + 1)
    lo = np.maximum(0, i - window)
    return np.asarray((c[i] - c[lo]) / (i - lo), dtype=np.float64)


def write_csv(path: Path, rows: list[tuple[float, ...]]) -> None:
    """Write the episode records (:data:`COLUMNS`)."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        w.writerows(rows)


def read_csv(path: Path) -> dict[str, NDArray[np.float64]]:
    """The columns of a ``learning_curve.csv`` as arrays."""
    with path.open(newline="") as fh:
        r = csv.DictReader(fh)
        rows = list(r)
    return {c: np.array([float(row[c]) for row in rows], dtype=np.float64) for c in COLUMNS}


def plot(records: dict[str, NDArray[np.float64]], path: Path, window: int = 50,
         title: str = "") -> None:
    """Write the three-panel learning-curve PNG of ``records`` (columns of :data:`COLUMNS`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = records["timesteps"]
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.5), sharex=True)
    panels = (
        ("return", "episode return"),
        ("landmarks", "landmarks discovered"),
        ("collided", "collision rate"),
    )
    for ax, (key, label) in zip(axes, panels, strict=True):
        v = records[key]
        if key != "collided":
            ax.plot(t, v, ".", ms=2, alpha=0.25, color="tab:blue")
        ax.plot(t, running_mean(v, window), "-", color="tab:red", lw=1.5,
                label=f"mean of last {window} episodes")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[2].set_ylim(-0.05, 1.05)
    axes[2].set_xlabel("timesteps")
    if title:
        axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class LearningCurveCallback(BaseCallback):
    """Records finished episodes and writes the learning-curve CSV and PNG into ``out_dir``.

    Args:
        out_dir: the run directory.
        window: running-mean window [episodes].
        every: also write the files every this many rollouts (``0``: only at the end).
        title: the plot's title.
    """

    def __init__(self, out_dir: str | Path, window: int = 50, every: int = 20,
                 title: str = "") -> None:
        super().__init__()
        self.out_dir = Path(out_dir)
        self.window = int(window)
        self.every = int(every)
        self.title = title
        self.rows: list[tuple[float, ...]] = []
        self._rollouts = 0

    def _on_step(self) -> bool:
        infos: Any = self.locals.get("infos", ())
        for info in infos:
            ep = info.get("episode")
            if ep is None:
                continue
            n_seen = info.get("n_seen", math.nan)
            self.rows.append(
                (
                    float(self.num_timesteps),
                    float(ep["r"]),
                    float(n_seen),
                    float(bool(info.get("collided", False))),
                    float(ep["l"]),
                )
            )
        return True

    def _on_rollout_end(self) -> None:
        self._rollouts += 1
        if self.every and self._rollouts % self.every == 0:
            self.write()

    def _on_training_end(self) -> None:
        self.write()

    def write(self) -> None:
        """Write ``learning_curve.csv`` and (with at least one episode) the PNG."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_csv(self.out_dir / CSV_FILE, self.rows)
        if self.rows:
            arr = np.asarray(self.rows, dtype=np.float64)
            records = {c: arr[:, i] for i, c in enumerate(COLUMNS)}
            plot(records, self.out_dir / PNG_FILE, self.window, self.title)


__all__ = [
    "COLUMNS",
    "CSV_FILE",
    "PNG_FILE",
    "LearningCurveCallback",
    "plot",
    "read_csv",
    "running_mean",
    "write_csv",
]
