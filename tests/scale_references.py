"""Recorded beliefs of the filters before the shared landmark storage (issue 15).

``tests/data/scale_reference.npz`` was written by this module from the filters as they were
*before* the landmark maps moved to shared (copy-on-write) storage: FastSLAM 1.0 and 2.0 ×
every built-in resampler × known and ML association, ``STEPS`` steps of the paper world's lap
(an observation every step) and of a sparse trace (observations every 8th step, FastSLAM 2.0
carrying its prior in between), 20 particles, filter seed 23. Per run it holds every step's
pose mean (and ESS), and every ``EVERY``-th step's pose covariance, weights, ancestors and
landmark means (known association: ``(F, 2)``, NaN where unseen; ML: the best particle's map,
padded with NaN to the largest map, plus every particle's map size).

Regenerate (only to extend it; the committed file is the reference)::

    PYTHONPATH=$PWD python -m tests.scale_references
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import filters
from grr_env.simulate import SimConfig, simulate
from grr_env.trace import Trace
from tests.fastslam_references import _head

PATH = Path(__file__).parent / "data" / "scale_reference.npz"
N_PARTICLES = 20
STEPS = 300
EVERY = 25
SEED = 23
RESAMPLERS: tuple[str, ...] = ("rsr", "grr", "systematic", "stratified", "multinomial", "residual")
FILTERS: tuple[str, ...] = ("fastslam1", "fastslam2")
ASSOCIATIONS: tuple[str, ...] = ("known", "ml")
#: the largest ML map padded into the record (rows beyond a map's size are NaN)
ML_ROWS = 80


def traces() -> dict[str, Trace]:
    """The two traces the references were recorded on (deterministic)."""
    sparse_cfg = SimConfig(
        dt=0.025, observe_every=8, sigma_v=0.1, sigma_g=math.radians(3.0), max_steps=None
    )
    return {
        "paper": _head(simulate("paper", "lap", seed=5), STEPS),
        "sparse": _head(simulate("paper", "lap", seed=6, config=sparse_cfg), STEPS),
    }


def cases() -> list[tuple[str, str, str, str]]:
    """``(trace, filter, resampler, association)`` of every recorded run."""
    out: list[tuple[str, str, str, str]] = []
    for a in ASSOCIATIONS:
        for f in FILTERS:
            for r in RESAMPLERS:
                out.append(("paper", f, r, a))
        for r in ("rsr", "grr", "stratified"):
            out.append(("sparse", "fastslam2", r, a))
    return out


def key(trace: str, filt: str, resampler: str, association: str) -> str:
    return f"{trace}__{filt}__{resampler}__{association}"


def record(trace: Trace, filt: str, resampler: str, association: str) -> dict[str, np.ndarray]:
    """Replay ``trace`` and collect the arrays that are compared to the references."""
    params: dict[str, Any] = {}
    if association == "ml":
        params["association"] = "ml"
    flt = filters.make(
        filt,
        resampler=resampler,
        n_particles=N_PARTICLES,
        seed=SEED,
        **params,
        **trace.filter_params(),
    )
    flt.reset(trace.initial_pose)
    t_n = len(trace)
    rows = len(range(0, t_n, EVERY))
    f = ML_ROWS if association == "ml" else trace.n_landmarks
    out: dict[str, np.ndarray] = {
        "pose_mean": np.empty((t_n, 3)),
        "ess": np.empty(t_n),
        "pose_cov": np.empty((rows, 3, 3)),
        "weights": np.empty((rows, N_PARTICLES)),
        "ancestors": np.empty((rows, N_PARTICLES), dtype=np.int16),
        "landmark_means": np.full((rows, f, 2), np.nan),
    }
    if association == "ml":
        out["landmark_counts"] = np.empty((rows, N_PARTICLES), dtype=np.int16)
    for t in range(t_n):
        flt.step(trace.controls[t], trace.observations(t), float(trace.dt[t]))
        b = flt.belief()
        out["pose_mean"][t] = b.pose_mean
        out["ess"][t] = b.ess
        if t % EVERY == 0:
            i = t // EVERY
            out["pose_cov"][i] = b.pose_cov
            out["weights"][i] = b.weights
            out["ancestors"][i] = b.ancestors
            lm = b.landmark_means
            if lm.shape[0] > f:
                raise ValueError(f"map of {lm.shape[0]} rows exceeds ML_ROWS = {f}")
            out["landmark_means"][i, : lm.shape[0]] = lm
            if association == "ml":
                out["landmark_counts"][i] = b.landmark_counts  # type: ignore[attr-defined]
    return out


def main() -> None:
    trs = traces()
    arrays: dict[str, np.ndarray] = {}
    for case in cases():
        tr, f, r, a = case
        for name, arr in record(trs[tr], f, r, a).items():
            arrays[f"{key(*case)}/{name}"] = arr
    PATH.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(PATH, **arrays)
    print(f"wrote {PATH} ({PATH.stat().st_size / 1024:.0f} KiB, {len(arrays)} arrays)")


if __name__ == "__main__":
    main()
