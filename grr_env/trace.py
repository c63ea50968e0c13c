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

from filters.motion import MOTION_MODELS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _check_shape(name: str, arr: Any, shape: tuple[int | None, ...]) -> None:
    """``ValueError`` unless ``arr`` is a real ndarray whose shape matches (``None``: any)."""
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"{name}: expected a numpy array, got {type(arr).__name__}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name}: expected a real-valued array, got dtype {arr.dtype}")
    if arr.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")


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
        true_ids: ``None`` when ``obs`` carries the true landmark ids; else the sensor reported
            no identities (``obs[:, 0]`` is all ``-1``, for filters with unknown association)
            and this ``(M,)`` int array holds each row's true landmark id for scoring, ``-1``
            for a false detection (clutter). See :meth:`truth_ids`.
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
    true_ids: IntArray | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check shapes, finiteness, offsets and ids; ``ValueError`` naming the field.

        ``T = len(controls)``, ``M = len(obs)``, ``F = n_landmarks``. Rules: ``motion_model`` is a
        known model; ``initial_pose (3,)``, ``controls (T, 2)``, ``dt (T,)`` (>= 0) and
        ``obs (M, 3)`` are finite; observation ids are integers in ``[0, F)`` and ranges are >= 0;
        ``obs_offsets (T + 1,)`` is an integer array starting at 0, non-decreasing, ending at
        ``M``; ``true_poses`` is ``None`` or ``(T + 1, 3)`` and ``landmarks`` ``None`` or
        ``(F, 2)``, finite except whole rows of NaN (unknown); ``model`` and ``meta`` are dicts.
        With ``true_ids`` (identities not reported): observation ids are all ``-1`` and
        ``true_ids`` is an ``(M,)`` integer array with values in ``[-1, F)``.
        """
        if self.motion_model not in MOTION_MODELS:
            raise ValueError(
                f"motion_model: unknown {self.motion_model!r}; valid: {', '.join(MOTION_MODELS)}"
            )
        if isinstance(self.n_landmarks, bool) or not isinstance(self.n_landmarks, int | np.integer):
            raise ValueError(f"n_landmarks: expected an int, got {self.n_landmarks!r}")
        if self.n_landmarks < 0:
            raise ValueError(f"n_landmarks: expected >= 0, got {self.n_landmarks}")
        arrays = {
            "initial_pose": (self.initial_pose, (3,)),
            "controls": (self.controls, (None, 2)),
            "dt": (self.dt, (None,)),
            "obs": (self.obs, (None, 3)),
        }
        for name, (arr, shape) in arrays.items():
            _check_shape(name, arr, shape)
            if not np.isfinite(arr).all():
                raise ValueError(f"{name}: NaN or infinite value")
        n = self.controls.shape[0]
        m = self.obs.shape[0]
        if self.dt.shape[0] != n:
            raise ValueError(f"dt: expected {n} entries (one per control), got {self.dt.shape[0]}")
        if (self.dt < 0).any():
            raise ValueError(f"dt: negative step at index {int(np.flatnonzero(self.dt < 0)[0])}")
        off = np.asarray(self.obs_offsets)
        if not np.issubdtype(off.dtype, np.integer):
            raise ValueError(f"obs_offsets: expected an integer array, got dtype {off.dtype}")
        if off.shape != (n + 1,):
            raise ValueError(f"obs_offsets: expected shape ({n + 1},), got {off.shape}")
        if off[0] != 0 or off[-1] != m:
            raise ValueError(f"obs_offsets: must start at 0 and end at len(obs) = {m}")
        if (np.diff(off) < 0).any():
            raise ValueError("obs_offsets: must be non-decreasing")
        if self.true_ids is not None:
            _check_shape("true_ids", self.true_ids, (m,))
            tid = self.true_ids
            if (tid != np.round(tid)).any() or (tid < -1).any() or (tid >= self.n_landmarks).any():
                raise ValueError(
                    f"true_ids: expected integer ids in [-1, {self.n_landmarks}) (-1: false "
                    "detection)"
                )
            if m and (self.obs[:, 0] != -1).any():
                raise ValueError(
                    "obs: with true_ids (identities not reported) column 0 must be -1 throughout"
                )
        elif m:
            ids = self.obs[:, 0]
            if (ids != np.round(ids)).any():
                raise ValueError("obs: landmark ids (column 0) must be integers")
            if (ids < 0).any() or (ids >= self.n_landmarks).any():
                raise ValueError(
                    f"obs: landmark ids must be in [0, {self.n_landmarks}), "
                    f"got {int(ids.min())}..{int(ids.max())}"
                )
            if (self.obs[:, 1] < 0).any():
                raise ValueError("obs: negative range (column 1)")
        for name, opt, shape in (
            ("true_poses", self.true_poses, (n + 1, 3)),
            ("landmarks", self.landmarks, (self.n_landmarks, 2)),
        ):
            if opt is None:
                continue
            _check_shape(name, opt, shape)
            nan = np.isnan(opt)
            if np.isinf(opt).any() or (nan.any(axis=1) & ~nan.all(axis=1)).any():
                raise ValueError(f"{name}: infinite value or partly-NaN row")
        if not isinstance(self.model, dict):
            raise ValueError(f"model: expected a dict, got {type(self.model).__name__}")
        if not isinstance(self.meta, dict):
            raise ValueError(f"meta: expected a dict, got {type(self.meta).__name__}")

    def __len__(self) -> int:
        return int(self.controls.shape[0])

    def observations(self, t: int) -> FloatArray:
        """``(k, 3)`` observations of step ``t``."""
        return self.obs[self.obs_offsets[t] : self.obs_offsets[t + 1]]

    @property
    def ids_reported(self) -> bool:
        """Whether the observations carry landmark identities (``true_ids is None``)."""
        return self.true_ids is None

    def truth_ids(self) -> IntArray:
        """``(M,)`` true landmark id of every observation row (``-1``: false detection), from
        ``true_ids`` where identities were not reported, else from ``obs[:, 0]``."""
        if self.true_ids is not None:
            return np.asarray(self.true_ids, dtype=np.intp)
        return self.obs[:, 0].astype(np.intp)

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
        if self.true_ids is not None:
            arrays["true_ids"] = self.true_ids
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
                true_ids=z["true_ids"].astype(np.intp) if "true_ids" in z else None,
            )
