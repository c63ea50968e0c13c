"""Trace: one recorded run — controls, observations and (where known) ground truth.

The spine of the project: the simulator (:func:`grr_env.simulate.simulate`) and the real-data
loader (:mod:`grr_env.mrclam`) both produce a :class:`Trace`; every filter replays one
(:func:`replay_filter`), so a comparison on one trace is paired (common random numbers).

Step ``t`` (``0 <= t < T``) applies ``controls[t]`` over ``dt[t]`` seconds, then takes the
observations ``observations(t)``; ``true_poses[t + 1]`` is the true pose after step ``t`` and
``true_poses[0]`` the start.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Trace:
    """A run to replay.

    Attributes:
        motion_model: ``"bicycle"`` (controls ``(V [m/s], G [rad])``) or ``"unicycle"``
            (``(v [m/s], omega [rad/s])``).
        initial_pose: ``(3,)`` pose the filter starts from (``x, y [m], theta [rad]``).
        controls: ``(T, 2)`` controls as the filter sees them (noisy, for simulated traces).
        dt: ``(T,)`` step lengths [s].
        obs: ``(M, 3)`` all observations ``(landmark_id, range [m], bearing [rad])``, by step.
        obs_offsets: ``(T + 1,)`` int; step ``t`` observed ``obs[obs_offsets[t]:obs_offsets[t+1]]``.
        n_landmarks: landmark id capacity ``F`` (ids are ``0 .. F-1``).
        true_poses: ``(T + 1, 3)`` true poses, or ``None`` where unknown.
        landmarks: ``(F, 2)`` true landmark positions by id (NaN rows: unknown), or ``None``.
        model: the noise/vehicle model the filter should assume: ``wheelbase`` [m],
            ``control_cov`` (2x2 list), ``obs_cov`` (2x2 list), and optional extras.
        meta: free-form provenance (world, route, seed, dataset, robot, ...), JSON-serialisable.
    """

    motion_model: str
    initial_pose: FloatArray
    controls: FloatArray
    dt: FloatArray
    obs: FloatArray
    obs_offsets: IntArray
    n_landmarks: int
    true_poses: FloatArray | None = None
    landmarks: FloatArray | None = None
    model: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.controls.shape[0])

    def observations(self, t: int) -> FloatArray:
        """``(k, 3)`` observations of step ``t``."""
        return self.obs[self.obs_offsets[t] : self.obs_offsets[t + 1]]

    @property
    def times(self) -> FloatArray:
        """``(T + 1,)`` elapsed time [s] at the start and after each step."""
        return np.concatenate([[0.0], np.cumsum(self.dt)])

    def filter_params(self) -> dict[str, Any]:
        """Keyword arguments for :func:`filters.make` matching this trace's models."""
        params: dict[str, Any] = {
            "n_landmarks": self.n_landmarks,
            "motion": self.motion_model,
            "control_cov": np.asarray(self.model["control_cov"], dtype=np.float64),
            "obs_cov": np.asarray(self.model["obs_cov"], dtype=np.float64),
        }
        if "wheelbase" in self.model:
            params["wheelbase"] = float(self.model["wheelbase"])
        return params

    def save(self, path: str | Path) -> None:
        """Write to a ``.npz`` file (model and meta as JSON)."""
        arrays: dict[str, Any] = {
            "initial_pose": self.initial_pose,
            "controls": self.controls,
            "dt": self.dt,
            "obs": self.obs,
            "obs_offsets": self.obs_offsets,
        }
        if self.true_poses is not None:
            arrays["true_poses"] = self.true_poses
        if self.landmarks is not None:
            arrays["landmarks"] = self.landmarks
        header = {
            "motion_model": self.motion_model,
            "n_landmarks": self.n_landmarks,
            "model": self.model,
            "meta": self.meta,
        }
        np.savez_compressed(Path(path), header=np.array(json.dumps(header)), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Trace:
        """Read a file written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            return cls(
                motion_model=header["motion_model"],
                initial_pose=z["initial_pose"],
                controls=z["controls"],
                dt=z["dt"],
                obs=z["obs"],
                obs_offsets=z["obs_offsets"].astype(np.intp),
                n_landmarks=int(header["n_landmarks"]),
                true_poses=z["true_poses"] if "true_poses" in z else None,
                landmarks=z["landmarks"] if "landmarks" in z else None,
                model=header["model"],
                meta=header["meta"],
            )
