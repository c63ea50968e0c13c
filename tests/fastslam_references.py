"""Recorded FastSLAM beliefs: the bit-for-bit regression references of ``tests/data``.

``tests/data/fastslam_reference.npz`` was written by this module *before* FastSLAM 2.0 learned
to carry the motion prior between observations (issue 16), from the filter as it was then (per-step
proposal). It holds, for FastSLAM 1.0 and 2.0 × every built-in resampler on two short simulated
traces, every step's pose mean and covariance, normalised weights and ancestors, and every
``LM_EVERY``-th step's landmark means:

* ``paper``: the paper world's lap, the default simulation (an observation every step), 60 steps;
* ``sparse``: the same lap with controls at 40 Hz and observations every 8th step (the original
  simulator's ``observe_every``; 5 Hz), 160 steps, plus FastSLAM 2.0 with stratified resampling
  at ``ESS < 0.75 N`` (Bailey's policy).

Regenerate (only to extend it; the committed file is the reference)::

    PYTHONPATH=$PWD python -m tests.fastslam_references
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

import filters
from grr_env.simulate import SimConfig, simulate
from grr_env.trace import Trace

PATH = Path(__file__).parent / "data" / "fastslam_reference.npz"
N_PARTICLES = 20
LM_EVERY = 10
RESAMPLERS: tuple[str, ...] = ("rsr", "grr", "systematic", "stratified", "multinomial", "residual")
FILTERS: tuple[str, ...] = ("fastslam1", "fastslam2")


def traces() -> dict[str, Trace]:
    """The two short traces the references were recorded on (deterministic)."""
    sparse_cfg = SimConfig(
        dt=0.025, observe_every=8, sigma_v=0.1, sigma_g=math.radians(3.0), max_steps=None
    )
    return {
        "paper": _head(simulate("paper", "lap", seed=3), 60),
        "sparse": _head(simulate("paper", "lap", seed=4, config=sparse_cfg), 160),
    }


def _head(trace: Trace, steps: int) -> Trace:
    off = trace.obs_offsets[: steps + 1]
    return Trace(
        motion_model=trace.motion_model,
        initial_pose=trace.initial_pose,
        controls=trace.controls[:steps],
        dt=trace.dt[:steps],
        obs=trace.obs[: off[-1]],
        obs_offsets=off,
        n_landmarks=trace.n_landmarks,
        true_poses=None if trace.true_poses is None else trace.true_poses[: steps + 1],
        landmarks=trace.landmarks,
        model=trace.model,
        meta=trace.meta,
    )


def cases() -> list[tuple[str, str, str, dict[str, Any]]]:
    """``(trace, filter, resampler, extra filter params)`` of every recorded run."""
    out: list[tuple[str, str, str, dict[str, Any]]] = []
    for tr in ("paper", "sparse"):
        for f in FILTERS:
            for r in RESAMPLERS:
                out.append((tr, f, r, {}))
    out.append(("sparse", "fastslam2", "stratified", {"resample_threshold": 0.75}))
    return out


def key(trace: str, filt: str, resampler: str, params: dict[str, Any]) -> str:
    tag = "_thr" if "resample_threshold" in params else ""
    return f"{trace}__{filt}__{resampler}{tag}"


def record(trace: Trace, filt: str, resampler: str, **params: Any) -> dict[str, np.ndarray]:
    """Replay ``trace`` and collect the per-step arrays that are compared bit for bit."""
    flt = filters.make(
        filt, resampler=resampler, n_particles=N_PARTICLES, seed=17, **params,
        **trace.filter_params(),
    )
    flt.reset(trace.initial_pose)
    t_n = len(trace)
    out = {
        "pose_mean": np.empty((t_n, 3)),
        "pose_cov": np.empty((t_n, 3, 3)),
        "weights": np.empty((t_n, N_PARTICLES)),
        "ancestors": np.empty((t_n, N_PARTICLES), dtype=np.int16),
        "landmark_means": np.empty((len(range(0, t_n, LM_EVERY)), trace.n_landmarks, 2)),
    }
    for t in range(t_n):
        flt.step(trace.controls[t], trace.observations(t), float(trace.dt[t]))
        b = flt.belief()
        out["pose_mean"][t] = b.pose_mean
        out["pose_cov"][t] = b.pose_cov
        out["weights"][t] = b.weights
        out["ancestors"][t] = b.ancestors
        if t % LM_EVERY == 0:
            out["landmark_means"][t // LM_EVERY] = b.landmark_means
    return out


def main() -> None:
    trs = traces()
    arrays: dict[str, np.ndarray] = {}
    for tr, f, r, params in cases():
        for name, arr in record(trs[tr], f, r, **params).items():
            arrays[f"{key(tr, f, r, params)}/{name}"] = arr
    PATH.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(PATH, **arrays)
    print(f"wrote {PATH} ({PATH.stat().st_size / 1024:.0f} KiB, {len(arrays)} arrays)")


if __name__ == "__main__":
    main()
