"""``grr-slam replay``: the filters over a real MRCLAM log, scored against Vicon ground truth.

The comparison harness (:mod:`grr_env.study`) runs filters × resamplers × seeds on *simulated*
traces; a replay runs them on one *recorded* trace (:func:`grr_env.mrclam.load_mrclam`). The data
are fixed, so the runs of a replay differ only in the filter's seed — run ``i`` uses the filter
seed of :func:`grr_env.study.config.run_seeds` ``(seed, i)``, the same for every resampler — and
the harness's paired statistics (GRR − RSR over seeds) apply unchanged. Everything else is the
harness's, composed through its public functions:

* :class:`ReplayConfig` is a :class:`~grr_env.study.config.StudyConfig` whose configuration hash
  covers the *content* of the loaded trace (controls, observations, ground truth, noise model:
  :func:`trace_fingerprint`) instead of a simulated world;
* :func:`replay_seed` is the harness's seed task (``run_study(task_fn=...)``): it loads the
  trace (cached per process) and calls :func:`grr_env.study.runner.replay`, so records, metrics
  (pose RMS against Vicon, landmark errors against the landmark ground truth, NEES, diversity,
  GRR selection), atomic storage and resuming are the harness's;
* summaries come from :func:`grr_env.study.aggregate.summarize` and
  :func:`grr_env.study.report.summary_markdown` / :func:`~grr_env.study.report.rows_to_csv`,
  figures from :func:`grr_env.study.plots.study_figures`.

Added here: a **dead-reckoning** baseline (:func:`dead_reckoning_record`: odometry integrated
from the true start pose; its covariance propagated with the same control noise the filters
assume; its map = the running mean of the sightings projected from the dead-reckoned pose),
scored with the harness's per-run metric functions; the **path figures** (estimated vs true path,
landmark estimates with their 95 % covariance ellipses, per resampler); **TUM export**
(:mod:`grr_env.tum`); **GRR diagnostics** (:func:`final_pass`: why GRR does or does not select
particles, per step); and the combined table over robots.

Noise. By default the trace carries :mod:`grr_env.mrclam`'s documented model (estimated on
Dataset 7 robot 1 and applied to every robot); ``noise="estimate"`` estimates it on the replayed
robot itself with :func:`grr_env.mrclam.estimate_noise` (control covariance
``diag(v_psd, omega_psd) / median dt``, observation covariance ``diag(range_sigma^2,
bearing_sigma^2)``). Biases are not corrected in either case.

Output of one robot (``out_dir``)::

    runs/<config-hash>/<run-key>.npz   atomic per-run records (resumable)
    summary.md, summary.csv            headline table + the harness's tables; tidy rows
    path_<resampler>.png               estimated vs true path, landmarks, ellipses (run 0)
    pose_error.png, nees.png, ...      the harness's figures
    tum/                               with tum=True: true.tum, dead_reckoning.tum,
                                       <filter>_<resampler>_r<run>.tum

Several robots: one such folder per robot (``out_dir/robotN``) and a combined ``summary.md`` /
``summary.csv`` in ``out_dir``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import hashlib
import io
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env import metrics
from grr_env.cli_types import name_list, non_negative_int, positive_float, positive_int
from grr_env.study.aggregate import (
    METRICS_BY_NAME,
    Analysis,
    Row,
    per_run_values,
    summarize,
)
from grr_env.study.config import RECORD_VERSION, StudyConfig, run_seeds
from grr_env.study.report import rows_to_csv, summary_markdown
from grr_env.study.runner import SeedTask, StudyResult, replay, run_study
from grr_env.study.stats import paired_mean_difference
from grr_env.study.store import Record, atomic_write_text
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]

#: Bumped when the replay-specific content of a record (the final-pass keys) changes meaning.
REPLAY_VERSION: int = 1
#: Robot numbers of an MRCLAM dataset.
MRCLAM_ROBOTS: tuple[int, ...] = (1, 2, 3, 4, 5)
#: Noise models: the documented robot-1 constants, or an estimate on the replayed robot.
NOISE_MODES: tuple[str, ...] = ("default", "estimate")
#: Label of the dead-reckoning rows (``filter`` column of ``summary.csv``).
DEAD_RECKONING: str = "dead_reckoning"
#: The per-run metrics reported for dead reckoning (the others need particles).
DR_METRICS: tuple[str, ...] = (
    "rms_pose_error",
    "rms_feature_error",
    "final_feature_error",
    "rms_heading_error",
    "median_nees",
    "nees_optimistic_fraction",
)
#: The headline metrics: (metric name, label, unit) of the summaries and the combined table.
HEADLINE: tuple[tuple[str, str, str], ...] = (
    ("rms_pose_error", "pose RMS", "m"),
    ("final_feature_error", "landmark RMS at the end", "m"),
    ("rms_feature_error", "landmark RMS over time", "m"),
    ("median_nees", "pose NEES (median over steps)", ""),
    ("nees_optimistic_fraction", "steps with NEES above the χ²(3) 97.5% bound", ""),
    ("grr_selected", "GRR-selected particles per step", ""),
)
#: χ²(2) 95 % quantile: the landmark covariance ellipses drawn enclose 95 %.
_CHI2_2_95: float = 5.991464547107979


# --------------------------------------------------------------------------- configuration


def _check_int(name: str, value: object, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value}")
    return int(value)


@dataclass(frozen=True)
class ReplayConfig(StudyConfig):
    """A replay of one robot's MRCLAM log: the harness's study fields plus the data source.

    The inherited ``world``, ``route`` and ``sim`` fields are unused. ``runs`` is the number of
    filter seeds; ``seed`` the study seed they derive from.

    Attributes:
        dataset: dataset directory (e.g. ``.../MRCLAM_Dataset7``).
        robot: robot number, 1-5.
        downsample: odometry intervals merged per filter step (:func:`load_mrclam`).
        t_start, t_end: time window [s] from the robot's first odometry sample (``None``: all).
        noise: ``"default"`` (the robot-1 constants of :mod:`grr_env.mrclam`) or ``"estimate"``.
        assign: how sightings attach to steps (``"interval"`` or ``"nearest"``).
    """

    dataset: str = ""
    robot: int = 1
    downsample: int = 1
    t_start: float | None = None
    t_end: float | None = None
    noise: str = "default"
    assign: str = "interval"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.dataset:
            raise ValueError("dataset: a dataset directory is needed")
        robot = _check_int("robot", self.robot, 1)
        if robot not in MRCLAM_ROBOTS:
            raise ValueError(f"robot must be one of 1-5 (MRCLAM has five robots), got {robot}")
        _check_int("downsample", self.downsample, 1)
        if self.noise not in NOISE_MODES:
            raise ValueError(f"noise must be one of {', '.join(NOISE_MODES)}, got {self.noise!r}")

    def validate_names(self) -> None:
        """Check the dataset directory, filter and resampler names (errors list valid ones)."""
        if not Path(self.dataset).is_dir():
            raise FileNotFoundError(f"no such dataset directory: {self.dataset}")
        self.validate_filters()

    def key_dict(self) -> dict[str, Any]:
        """What the configuration hash covers: the trace's content and the filter settings."""
        return {
            "record_version": RECORD_VERSION,
            "replay_version": REPLAY_VERSION,
            "source": "mrclam",
            "robot": int(self.robot),
            "noise": self.noise,
            "trace": trace_fingerprint(load_trace(self)),
            "seed": int(self.seed),
            "max_steps": self.max_steps,
            "particles": int(self.particles),
            "resample_threshold": self.resample_threshold,
            "frame_run": int(self.frame_run),
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description, without the unused simulation fields."""
        d = super().to_dict()
        for unused in ("world", "route", "sim"):
            d.pop(unused, None)
        return d


def parse_robots(text: str) -> tuple[int, ...]:
    """Robot numbers of ``--robot``: ``"3"``, ``"all"``, ``"1-5"``, ``"1,3"`` (1-5 each)."""
    spec = text.strip().lower()
    if spec == "all":
        return MRCLAM_ROBOTS
    out: list[int] = []
    for part in (p.strip() for p in spec.split(",")):
        bounds = part.split("-")
        try:
            if len(bounds) == 1:
                nums = [int(bounds[0])]
            elif len(bounds) == 2:
                lo, hi = int(bounds[0]), int(bounds[1])
                if hi < lo:
                    raise ValueError
                nums = list(range(lo, hi + 1))
            else:
                raise ValueError
        except ValueError:
            raise ValueError(
                f"robot must be a number 1-5, a range like 1-5, a list like 1,3 or 'all'; "
                f"got {text!r}"
            ) from None
        bad = [n for n in nums if n not in MRCLAM_ROBOTS]
        if bad:
            raise ValueError(f"robot must be one of 1-5 (MRCLAM has five robots), got {bad[0]}")
        out += [n for n in nums if n not in out]
    return tuple(out)


# --------------------------------------------------------------------------- the trace


@functools.lru_cache(maxsize=8)
def _load_trace_cached(
    dataset: str,
    robot: int,
    downsample: int,
    t_start: float | None,
    t_end: float | None,
    noise: str,
    assign: str,
) -> Trace:
    from grr_env.mrclam import estimate_noise, load_mrclam

    kw: dict[str, Any] = {
        "robot": robot,
        "t_start": t_start,
        "t_end": t_end,
        "downsample": downsample,
        "assign": assign,
    }
    trace = load_mrclam(dataset, **kw)
    if noise == "default":
        return trace
    est = estimate_noise(dataset, robot=robot)
    median_dt = float(np.median(trace.dt))
    ccov = np.diag([est["v_psd"], est["omega_psd"]]) / median_dt
    ocov = np.diag([est["range_sigma"] ** 2, est["bearing_sigma"] ** 2])
    trace = load_mrclam(dataset, control_cov=ccov, obs_cov=ocov, **kw)
    model = {
        **trace.model,
        "control_psd": [est["v_psd"], est["omega_psd"]],
        "noise_source": f"estimate_noise(robot {robot}) on the replayed robot",
        "noise_estimate": est,
    }
    return dataclasses.replace(trace, model=model)


def load_trace(config: ReplayConfig) -> Trace:
    """The trace ``config`` replays (cached per process; see :class:`ReplayConfig`)."""
    return _load_trace_cached(
        str(Path(config.dataset).resolve()),
        int(config.robot),
        int(config.downsample),
        config.t_start,
        config.t_end,
        config.noise,
        config.assign,
    )


def trace_fingerprint(trace: Trace) -> str:
    """SHA-256 (16 hex digits) of what a filter sees and is scored on: motion model, initial
    pose, controls, step lengths, observations, ground truth and the noise model."""
    h = hashlib.sha256()
    header = {"motion_model": trace.motion_model, "n_landmarks": trace.n_landmarks}
    model = {k: v for k, v in trace.model.items() if k in ("control_cov", "obs_cov", "wheelbase")}
    h.update(json.dumps([header, model], sort_keys=True).encode())
    for arr in (
        trace.initial_pose,
        trace.controls,
        trace.dt,
        trace.obs,
        trace.obs_offsets,
        trace.true_poses,
        trace.landmarks,
    ):
        if arr is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(arr)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- runs


def final_pass(
    trace: Trace,
    config: StudyConfig,
    filter_name: str,
    resampler: str,
    filter_seed: int,
) -> Record:
    """Re-run one (filter, resampler, seed) exactly as :func:`grr_env.study.runner.replay` does
    and keep what its record lacks: the final map and GRR's per-step group statistics.

    The filter is built with the same arguments and stepped over the same steps, so with one
    seed it reproduces the record bit for bit (``pass_pose_mean`` equals the record's
    ``pose_mean``). Returns (``T`` steps, ``F`` landmarks):

    ========================= ========= ===================================================
    ``final_landmark_means``  (F, 2)    belief's landmark means after the last step [m]
    ``final_landmark_covs``   (F, 2, 2) their mixture covariances [m²]
    ``final_seen``            (F,)      landmarks mapped
    ``pass_pose_mean``        (T, 3)    the belief's pose means (the record's, again)
    ``diag_has_obs``          (T,)      the step had sightings of already-mapped landmarks
    ``diag_uniform``          (T,)      the pre-resampling weights were all equal
    ``diag_above_mean``       (T,)      particles with weight > weight_floor / N
    ``diag_cells``            (T,)      GRR groups (KD cells with >= min_group_size members)
    ``diag_cells_floor``      (T,)      groups whose every member has w > weight_floor / N
    ``diag_cells_even``       (T,)      groups with (max w - min w) / max w < evenness
    ``diag_cells_both``       (T,)      groups meeting both (GRR's qualifying groups)
    ``diag_min_unevenness``   (T,)      smallest (max - min) / max over the floor-passing
                                        groups (NaN: none passed the floor)
    ========================= ========= ===================================================

    The ``diag_*`` arrays are NaN/zero unless the resampler reports a GRR selection.
    """
    import filters

    t_steps = len(trace) if config.max_steps is None else min(len(trace), config.max_steps)
    params = config.params_for(resampler)
    flt = filters.make(
        filter_name,
        resampler=resampler,
        n_particles=config.particles,
        seed=filter_seed,
        resample_threshold=config.resample_threshold,
        resampler_params=params or None,
        **trace.filter_params(),
    )
    flt.reset(np.asarray(trace.initial_pose, dtype=np.float64))
    floor = float(getattr(flt.resampler, "weight_floor", 1.0))
    evenness = float(getattr(flt.resampler, "evenness", 0.3))
    min_size = int(getattr(flt.resampler, "min_group_size", 2))
    n = config.particles
    pose_mean = np.full((t_steps, 3), np.nan)
    has_obs = np.zeros(t_steps, dtype=bool)
    uniform = np.zeros(t_steps, dtype=bool)
    above = np.zeros(t_steps, dtype=np.int32)
    cells_n = np.zeros(t_steps, dtype=np.int32)
    cells_floor = np.zeros(t_steps, dtype=np.int32)
    cells_even = np.zeros(t_steps, dtype=np.int32)
    cells_both = np.zeros(t_steps, dtype=np.int32)
    min_uneven = np.full(t_steps, np.nan)
    b = flt.belief()
    for t in range(t_steps):
        obs = trace.observations(t)
        known = np.asarray(flt.seen)[obs[:, 0].astype(np.intp)] if obs.shape[0] else obs[:0, 0]
        has_obs[t] = bool(np.any(known))
        try:
            flt.step(trace.controls[t], obs, float(trace.dt[t]))
        except filters.FilterDivergedError:
            break
        b = flt.belief()
        pose_mean[t] = b.pose_mean
        w = b.pre_resample_weights
        uniform[t] = bool(np.max(w) == np.min(w))
        above[t] = int(np.count_nonzero(w > floor / n))
        if b.grr is None:
            continue
        _, inv, sizes = np.unique(b.grr.cells, return_inverse=True, return_counts=True)
        w_min = np.full(sizes.shape[0], np.inf)
        w_max = np.full(sizes.shape[0], -np.inf)
        np.minimum.at(w_min, inv, w)
        np.maximum.at(w_max, inv, w)
        group = sizes >= min_size
        ok_floor = group & (w_min > floor / n)
        with np.errstate(invalid="ignore", divide="ignore"):
            uneven = (w_max - w_min) / w_max
        ok_even = group & (w_max - w_min < evenness * w_max)
        cells_n[t] = int(np.count_nonzero(group))
        cells_floor[t] = int(np.count_nonzero(ok_floor))
        cells_even[t] = int(np.count_nonzero(ok_even))
        cells_both[t] = int(np.count_nonzero(ok_floor & ok_even))
        if ok_floor.any():
            min_uneven[t] = float(np.min(uneven[ok_floor]))
    return {
        "final_landmark_means": np.asarray(b.landmark_means, dtype=np.float64),
        "final_landmark_covs": np.asarray(b.landmark_covs, dtype=np.float64),
        "final_seen": np.asarray(b.seen, dtype=bool),
        "pass_pose_mean": pose_mean,
        "diag_has_obs": has_obs,
        "diag_uniform": uniform,
        "diag_above_mean": above,
        "diag_cells": cells_n,
        "diag_cells_floor": cells_floor,
        "diag_cells_even": cells_even,
        "diag_cells_both": cells_both,
        "diag_min_unevenness": min_uneven,
    }


def replay_seed(task: SeedTask) -> list[tuple[str, Record]]:
    """The harness's seed task on the recorded trace: each pending (filter, resampler) of run
    ``task.run_index`` replayed with that run's filter seed. The frame run's records also hold
    :func:`final_pass`'s keys (for the path figures and the GRR diagnostics)."""
    config = task.config
    if not isinstance(config, ReplayConfig):
        raise TypeError(f"replay_seed needs a ReplayConfig, got {type(config).__name__}")
    trace = load_trace(config)
    _, filter_seed = run_seeds(config.seed, task.run_index)
    frame = task.run_index == config.frame_run
    out: list[tuple[str, Record]] = []
    for filter_name, resampler, key in task.combos:
        rec = replay(trace, config, filter_name, resampler, filter_seed, keep_frame=frame)
        rec["run_index"] = np.asarray(task.run_index)
        if frame:
            rec.update(final_pass(trace, config, filter_name, resampler, filter_seed))
        out.append((key, rec))
    return out


# --------------------------------------------------------------------------- dead reckoning


def dead_reckoning_record(trace: Trace) -> Record:
    """Odometry-only baseline, as a record with the harness's keys (module docstring).

    * ``pose_mean`` ``(T, 3)``: :func:`grr_env.simulate.dead_reckoning` after each step;
    * ``pose_cov`` ``(T, 3, 3)``: ``P' = Gx P Gx^T + Gu Q Gu^T`` from ``P = 0`` with the
      trace's control covariance ``Q`` (the filters' own), Jacobians at the dead-reckoned pose;
    * map: each landmark at the mean of its sightings so far projected from the dead-reckoned
      pose of the sighting's step, ``p_xy + r (cos(theta + b), sin(theta + b))``;
    * ``pose_error``, ``heading_error``, ``nees``, ``feature_rms``, ``final_feature_errors``,
      ``times``, ``n_seen``: as in :func:`grr_env.study.runner.replay`.
    """
    from filters.motion import jacobians, wrap_angle
    from grr_env.simulate import dead_reckoning

    if trace.true_poses is None:
        raise ValueError("dead reckoning is scored against ground truth: trace has no true_poses")
    t_steps = len(trace)
    poses = dead_reckoning(trace)
    truth = np.asarray(trace.true_poses, dtype=np.float64)[1:]
    q = np.asarray(trace.model["control_cov"], dtype=np.float64)
    wheelbase = float(trace.model.get("wheelbase", 1.0))
    cov = np.zeros((t_steps, 3, 3))
    p = np.zeros((3, 3))
    for t in range(t_steps):
        gx, gu = jacobians(
            trace.motion_model, poses[t], trace.controls[t], float(trace.dt[t]), wheelbase
        )
        p = gx[0] @ p @ gx[0].T + gu[0] @ q @ gu[0].T
        cov[t] = p
    est = poses[1:]
    f = trace.n_landmarks
    true_lm = (
        np.asarray(trace.landmarks, dtype=np.float64)
        if trace.landmarks is not None
        else np.full((f, 2), np.nan)
    )
    step_of = np.repeat(np.arange(t_steps), np.diff(trace.obs_offsets))
    ids = trace.obs[:, 0].astype(np.intp)
    at = est[step_of]
    ang = at[:, 2] + trace.obs[:, 2]
    proj = at[:, :2] + trace.obs[:, 1:2] * np.column_stack([np.cos(ang), np.sin(ang)])
    sums = np.zeros((t_steps, f, 2))
    counts = np.zeros((t_steps, f))
    np.add.at(sums, (step_of, ids), proj)
    np.add.at(counts, (step_of, ids), 1.0)
    sums = np.cumsum(sums, axis=0)
    counts = np.cumsum(counts, axis=0)
    seen = counts > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(seen[..., None], sums / counts[..., None], np.nan)
    feature_rms = np.array(
        [metrics.feature_rms(means[t], true_lm, seen[t]) for t in range(t_steps)]
    )
    final = metrics.feature_errors(means[-1], true_lm, seen[-1]) if t_steps else np.full(f, np.nan)
    return {
        "times": np.asarray(trace.times, dtype=np.float64)[1:],
        "pose_mean": est,
        "pose_cov": cov,
        "pose_error": metrics.position_errors(est, truth),
        "heading_error": np.asarray(wrap_angle(est[:, 2] - truth[:, 2]), dtype=np.float64),
        "nees": metrics.pose_nees(est, cov, truth),
        "feature_rms": feature_rms,
        "n_seen": seen.sum(axis=1).astype(np.int32),
        "final_feature_errors": final,
        "final_landmark_means": means[-1] if t_steps else np.full((f, 2), np.nan),
    }


def dead_reckoning_rows(record: Record, analysis: Analysis) -> list[Row]:
    """``summary.csv`` rows of the dead-reckoning baseline (:data:`DR_METRICS`, one value)."""
    rows = []
    for name in DR_METRICS:
        spec = METRICS_BY_NAME[name]
        assert spec.fn is not None
        v = float(spec.fn(record, analysis))
        rows.append(
            Row(name, DEAD_RECKONING, "odometry", "value", v, float("nan"), 1, unit=spec.unit)
        )
    return rows


# --------------------------------------------------------------------------- one robot


@dataclass
class RobotReplay:
    """What :func:`replay_robot` produced for one robot."""

    config: ReplayConfig
    trace: Trace
    result: StudyResult
    rows: list[Row]
    per_run: dict[tuple[str, str], dict[str, FloatArray]]
    dead_reckoning: Record
    dr_values: dict[str, float]
    grr_diagnostics: dict[str, dict[str, float]]
    summary_csv: Path
    summary_md: Path
    figures: list[str]
    tum_files: list[str]


def grr_diagnostics(record: Record) -> dict[str, float]:
    """Summary of :func:`final_pass`'s ``diag_*`` arrays of one GRR record (run 0).

    Fractions of steps: with sightings of mapped landmarks (``obs_steps``), with all weights
    equal (``uniform_steps``); mean over steps with / without such sightings of the groups per
    step, of those passing the weight floor, the evenness test and both; the median smallest
    unevenness of the floor-passing groups; the selected-particle count per step; the steps
    where GRR selected anything and how many particles it selected there.
    """
    has = np.asarray(record["diag_has_obs"], dtype=bool)
    out: dict[str, float] = {
        "steps": float(has.size),
        "obs_steps": float(np.mean(has)) if has.size else float("nan"),
        "uniform_steps": float(np.mean(np.asarray(record["diag_uniform"], dtype=bool))),
        "uniform_obs_steps": _mean_where(np.asarray(record["diag_uniform"], float), has),
        "groups": _mean_where(np.asarray(record["diag_cells"], float), np.ones_like(has)),
    }
    for tag, mask in (("obs", has), ("no_obs", ~has)):
        out[f"above_mean_{tag}"] = _mean_where(np.asarray(record["diag_above_mean"], float), mask)
        for key in ("floor", "even", "both"):
            vals = np.asarray(record[f"diag_cells_{key}"], dtype=np.float64)
            out[f"groups_{key}_{tag}"] = _mean_where(vals, mask)
        sel = np.asarray(record["grr_selected"], dtype=np.float64)
        out[f"selected_{tag}"] = _mean_where(sel, mask)
    sel_all = np.asarray(record["grr_selected"], dtype=np.float64)
    picked = np.isfinite(sel_all) & (sel_all > 0)
    out["selection_steps"] = float(np.count_nonzero(picked))
    out["selected_when_selecting"] = float(sel_all[picked].mean()) if picked.any() else 0.0
    mu = np.asarray(record["diag_min_unevenness"], dtype=np.float64)
    mu = mu[np.isfinite(mu)]
    out["median_min_unevenness"] = float(np.median(mu)) if mu.size else float("nan")
    out["floor_passing_steps"] = float(mu.size)
    return out


def _mean_where(values: FloatArray, mask: NDArray[np.bool_]) -> float:
    v = np.asarray(values, dtype=np.float64)[np.asarray(mask, dtype=bool)]
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def replay_robot(
    config: ReplayConfig,
    out_dir: str | Path,
    *,
    analysis: Analysis | None = None,
    workers: int | None = 1,
    progress: bool | None = None,
    plots: bool = True,
    tum: bool = False,
) -> RobotReplay:
    """Run (or resume) ``config`` into ``out_dir``; write its summaries, figures, TUM files."""
    a = analysis or Analysis()
    config.validate_names()
    out = Path(out_dir)
    trace = load_trace(config)
    result = run_study(config, out, workers=workers, progress=progress, task_fn=replay_seed)
    rows = summarize(config, result.records, a)
    dr = dead_reckoning_record(_cut(trace, config.max_steps))
    rows += dead_reckoning_rows(dr, a)
    dr_values = {r.metric: r.mean for r in rows if r.filter == DEAD_RECKONING}
    per_run = {c: per_run_values(recs, a) for c, recs in result.records.items()}
    diags = {
        f: grr_diagnostics(result.records[(f, "grr")][config.frame_run])
        for f in config.filters
        if "grr" in config.resamplers and config.frame_run < config.runs
    }
    figures: list[str] = []
    if plots:
        from grr_env.study.plots import study_figures

        figures = study_figures(config, result.records, out, a)
        if config.frame_run < config.runs:
            figures = path_figures(config, trace, result, dr, out) + figures
    tum_files = export_tum(trace, result, dr, out / "tum") if tum else []
    csv_path = out / "summary.csv"
    md_path = out / "summary.md"
    atomic_write_text(csv_path, rows_to_csv(rows))
    text = robot_markdown(config, trace, rows, per_run, dr_values, diags, a, figures)
    atomic_write_text(md_path, text)
    return RobotReplay(
        config, trace, result, rows, per_run, dr, dr_values, diags, csv_path, md_path,
        figures, tum_files,
    )  # fmt: skip


def _cut(trace: Trace, max_steps: int | None) -> Trace:
    """The first ``max_steps`` steps of ``trace`` (all when ``None``)."""
    if max_steps is None or max_steps >= len(trace):
        return trace
    k = int(max_steps)
    off = trace.obs_offsets[: k + 1]
    return dataclasses.replace(
        trace,
        controls=trace.controls[:k],
        dt=trace.dt[:k],
        obs=trace.obs[: int(off[-1])],
        obs_offsets=off,
        true_poses=None if trace.true_poses is None else trace.true_poses[: k + 1],
    )


# --------------------------------------------------------------------------- summaries


def _q(values: FloatArray) -> tuple[float, float, float, int]:
    """(median, 25 %, 75 % quantiles, count) of the finite values."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if not v.size:
        return float("nan"), float("nan"), float("nan"), 0
    lo, med, hi = np.quantile(v, [0.25, 0.5, 0.75])
    return float(med), float(lo), float(hi), int(v.size)


def _fmt(x: float, digits: int = 3) -> str:
    if not math.isfinite(x):
        return "–"
    ax = abs(x)
    if ax != 0 and (ax < 1e-3 or ax >= 1e4):
        return f"{x:.2e}"
    if ax >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}f}"


def _median_cell(values: FloatArray) -> str:
    med, lo, hi, n = _q(values)
    if n == 0:
        return "–"
    if n == 1:
        return _fmt(med)
    return f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]"


def _paired_cell(row: Row | None) -> str:
    if row is None or not math.isfinite(row.mean):
        return "–"
    p = "–" if not math.isfinite(row.p_value) else f"{row.p_value:.2g}"
    return (
        f"{_fmt(row.mean)} [{_fmt(row.ci_low)}, {_fmt(row.ci_high)}], "
        f"{row.rel_change * 100:+.1f}%, p={p}"
    )


def headline_table(
    config: ReplayConfig,
    rows: Sequence[Row],
    per_run: dict[tuple[str, str], dict[str, FloatArray]],
    dr_values: dict[str, float],
    filt: str,
) -> list[str]:
    """Markdown lines: the headline metrics, median [IQR] over seeds per resampler, dead
    reckoning, and each resampler's paired difference against the baseline."""
    base = config.baseline
    order = [base] + [r for r in config.resamplers if r != base]
    others = order[1:]
    head = ["metric"] + [f"{r.upper()}" for r in order] + ["dead reckoning"]
    head += [f"{o.upper()}−{base.upper()} [95% CI], change, p" for o in others]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    paired = {
        (r.metric, r.resampler): r
        for r in rows
        if r.filter == filt and r.kind == "paired_difference"
    }
    for name, label, unit in HEADLINE:
        cells = [f"{label}" + (f" [{unit}]" if unit else "")]
        for res in order:
            cells.append(_median_cell(per_run[(filt, res)][name]))
        cells.append(_fmt(dr_values[name]) if name in dr_values else "–")
        for o in others:
            cells.append(_paired_cell(paired.get((name, f"{o}-{base}"))))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


_DIAG_LABELS: tuple[tuple[str, str], ...] = (
    ("steps", "steps replayed"),
    ("obs_steps", "fraction of steps with a sighting of a mapped landmark"),
    ("uniform_steps", "fraction of steps with all weights equal"),
    ("uniform_obs_steps", "… of the steps with such a sighting"),
    ("groups", "GRR groups per step"),
    ("above_mean_obs", "particles above the weight floor, steps with sightings"),
    ("above_mean_no_obs", "particles above the weight floor, steps without"),
    ("groups_floor_obs", "groups with every member above the floor, steps with sightings"),
    ("groups_even_obs", "groups passing the evenness test, steps with sightings"),
    ("groups_both_obs", "qualifying groups (both), steps with sightings"),
    ("groups_floor_no_obs", "groups with every member above the floor, steps without"),
    ("groups_both_no_obs", "qualifying groups (both), steps without"),
    ("median_min_unevenness", "median unevenness (max−min)/max of the floor-passing groups"),
    ("floor_passing_steps", "steps with a floor-passing group"),
    ("selection_steps", "steps where GRR selected particles"),
    ("selected_when_selecting", "particles selected at those steps"),
    ("selected_obs", "GRR-selected particles per step, steps with sightings"),
    ("selected_no_obs", "GRR-selected particles per step, steps without"),
)


_DIAG_COUNTS: frozenset[str] = frozenset({"steps", "floor_passing_steps", "selection_steps"})


def _diag_value(key: str, value: float) -> str:
    return str(int(value)) if key in _DIAG_COUNTS and math.isfinite(value) else _fmt(value)


def robot_markdown(
    config: ReplayConfig,
    trace: Trace,
    rows: Sequence[Row],
    per_run: dict[tuple[str, str], dict[str, FloatArray]],
    dr_values: dict[str, float],
    diags: dict[str, dict[str, float]],
    analysis: Analysis,
    figures: Sequence[str],
) -> str:
    """The text of one robot's ``summary.md``: headline, GRR diagnostics, the harness's tables."""
    m = trace.meta
    t_steps = len(trace) if config.max_steps is None else min(len(trace), config.max_steps)
    out = [
        f"# Replay: {m.get('dataset', Path(config.dataset).name)}, robot {config.robot}",
        "",
        f"{t_steps} filter steps over {float(trace.times[t_steps]):.1f} s (downsample "
        f"{config.downsample}: median step {float(np.median(trace.dt)):.3f} s), "
        f"{int(trace.obs_offsets[t_steps])} landmark sightings; {config.particles} particles, "
        f"{config.runs} filter seeds (study seed {config.seed}), filters "
        f"{', '.join(config.filters)}, resamplers {', '.join(config.resamplers)} (baseline "
        f"`{config.baseline}`), configuration hash `{config.config_hash()}`.",
        f"Noise model ({config.noise}): {trace.model.get('noise_source', '?')}; control "
        f"covariance {np.round(np.asarray(trace.model['control_cov']), 8).tolist()}, "
        f"observation covariance {np.round(np.asarray(trace.model['obs_cov']), 8).tolist()}.",
        f"Sightings: {m.get('sightings_kept')} kept, {m.get('sightings_robot')} of robots and "
        f"{m.get('sightings_unknown_barcode')} of unknown barcodes dropped.",
    ]
    for filt in config.filters:
        out += [
            "",
            f"## Headline — {filt}",
            "",
            "Median [25%, 75%] over the filter seeds (the data are fixed); dead reckoning is",
            "deterministic. Differences are paired over seeds (bootstrap 95% CI of the mean",
            "difference, relative change of the means, Wilcoxon signed-rank p).",
            "",
            *headline_table(config, rows, per_run, dr_values, filt),
        ]
        if filt in diags:
            d = diags[filt]
            out += [
                "",
                f"### Why GRR selects (or not) — {filt}, run {config.frame_run}",
                "",
                "| measure | value |",
                "|---|---|",
                *[f"| {label} | {_diag_value(k, d[k])} |" for k, label in _DIAG_LABELS],
            ]
    harness = summary_markdown(config, rows, analysis, ())
    body = harness.split("\n## ", 1)[1] if "\n## " in harness else ""
    out += [
        "",
        "The sections below are the comparison harness's tables for these runs. The *(paper)*",
        "columns are the paper's simulation (Table III), not this data set.",
        "",
        "## " + body.rstrip("\n"),
        "",
        "## Dead reckoning",
        "",
        "The controls integrated from the true start pose (no sightings); covariance from the",
        "filters' control noise; map: mean of the sightings projected from that pose.",
    ]
    if figures:
        out += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in figures]
    return "\n".join(out) + "\n"


def combined_rows(replays: Sequence[RobotReplay], n_boot: int = 10_000) -> list[dict[str, Any]]:
    """One row per (robot, filter, metric) of the headline metrics, plus pooled ``all`` rows
    (paired over every robot × seed)."""
    out: list[dict[str, Any]] = []
    if not replays:
        return out
    cfg0 = replays[0].config
    base = cfg0.baseline
    others = [r for r in cfg0.resamplers if r != base]
    pooled: dict[tuple[str, str, str], list[FloatArray]] = {}
    for rr in replays:
        for filt in rr.config.filters:
            for name, _, unit in HEADLINE:
                row: dict[str, Any] = {"robot": rr.config.robot, "filter": filt, "metric": name}
                for res in rr.config.resamplers:
                    v = rr.per_run[(filt, res)][name]
                    pooled.setdefault((filt, name, res), []).append(v)
                    med, lo, hi, n = _q(v)
                    row.update({f"{res}_median": med, f"{res}_q25": lo, f"{res}_q75": hi})
                    row[f"{res}_n"] = n
                row["dead_reckoning"] = rr.dr_values.get(name, float("nan"))
                for o in others:
                    pr = _find(rr.rows, name, filt, f"{o}-{base}")
                    row.update(_paired_fields(o, base, pr))
                row["unit"] = unit
                out.append(row)
    for filt in cfg0.filters:
        for name, _, unit in HEADLINE:
            row = {"robot": "all", "filter": filt, "metric": name}
            for res in cfg0.resamplers:
                v = np.concatenate(pooled.get((filt, name, res), [np.zeros(0)]))
                med, lo, hi, n = _q(v)
                row.update({f"{res}_median": med, f"{res}_q25": lo, f"{res}_q75": hi})
                row[f"{res}_n"] = n
            dr = [rr.dr_values.get(name, float("nan")) for rr in replays]
            row["dead_reckoning"] = float(np.median(dr)) if dr else float("nan")
            for o in others:
                x = np.concatenate(pooled.get((filt, name, o), [np.zeros(0)]))
                y = np.concatenate(pooled.get((filt, name, base), [np.zeros(0)]))
                res_p = paired_mean_difference(x, y, seed=0, n_boot=n_boot)
                row.update(
                    {
                        f"{o}-{base}_diff": res_p.diff,
                        f"{o}-{base}_ci_low": res_p.diff_low,
                        f"{o}-{base}_ci_high": res_p.diff_high,
                        f"{o}-{base}_rel_change": res_p.rel,
                        f"{o}-{base}_p": res_p.p,
                        f"{o}-{base}_pairs": res_p.n,
                    }
                )
            row["unit"] = unit
            out.append(row)
    return out


def _find(rows: Sequence[Row], metric: str, filt: str, resampler: str) -> Row | None:
    for r in rows:
        if (r.metric, r.filter, r.resampler, r.kind) == (
            metric, filt, resampler, "paired_difference",
        ):  # fmt: skip
            return r
    return None


def _paired_fields(other: str, base: str, row: Row | None) -> dict[str, Any]:
    nan = float("nan")
    k = f"{other}-{base}"
    if row is None:
        return {f"{k}_{s}": nan for s in ("diff", "ci_low", "ci_high", "rel_change", "p")} | {
            f"{k}_pairs": 0
        }
    return {
        f"{k}_diff": row.mean,
        f"{k}_ci_low": row.ci_low,
        f"{k}_ci_high": row.ci_high,
        f"{k}_rel_change": row.rel_change,
        f"{k}_p": row.p_value,
        f"{k}_pairs": row.n,
    }


def _csv_value(v: Any) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else format(v, ".10g")
    return str(v)


def combined_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The text of the combined ``summary.csv`` (one row per robot, filter and metric)."""
    if not rows:
        return ""
    cols: list[str] = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_value(r.get(c, "")) for c in cols])
    return buf.getvalue()


def combined_markdown(
    replays: Sequence[RobotReplay], rows: Sequence[dict[str, Any]], command: str = ""
) -> str:
    """The text of the combined ``summary.md`` over robots."""
    if not replays:
        return ""
    cfg0 = replays[0].config
    base = cfg0.baseline
    order = [base] + [r for r in cfg0.resamplers if r != base]
    others = order[1:]
    out = [
        f"# Replay: {Path(cfg0.dataset).name}, robots "
        f"{', '.join(str(r.config.robot) for r in replays)}",
        "",
        f"{cfg0.particles} particles, {cfg0.runs} filter seeds per robot (study seed "
        f"{cfg0.seed}), downsample {cfg0.downsample}, noise `{cfg0.noise}`"
        + (f", window [{cfg0.t_start}, {cfg0.t_end}] s" if cfg0.t_start or cfg0.t_end else "")
        + ". Cells: median [25%, 75%] over seeds; *all*: over every robot × seed, paired"
        " difference over all those pairs; dead reckoning *all*: median over robots.",
    ]
    if command:
        out += ["", f"Command: `{command}`"]
    for filt in cfg0.filters:
        for name, label, unit in HEADLINE:
            head = ["robot"] + [r.upper() for r in order] + ["dead reckoning"]
            head += [f"{o.upper()}−{base.upper()} [95% CI], change, p" for o in others]
            out += [
                "",
                f"## {label}" + (f" [{unit}]" if unit else "") + f" — {filt}",
                "",
                "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head),
            ]
            for r in rows:
                if r["filter"] != filt or r["metric"] != name:
                    continue
                cells = [str(r["robot"])]
                for res in order:
                    med, lo, hi = r[f"{res}_median"], r[f"{res}_q25"], r[f"{res}_q75"]
                    cells.append(
                        "–" if not math.isfinite(med) else f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]"
                    )
                cells.append(_fmt(float(r["dead_reckoning"])))
                for o in others:
                    k = f"{o}-{base}"
                    d = r[f"{k}_diff"]
                    if not math.isfinite(d):
                        cells.append("–")
                        continue
                    p = r[f"{k}_p"]
                    cells.append(
                        f"{_fmt(d)} [{_fmt(r[f'{k}_ci_low'])}, {_fmt(r[f'{k}_ci_high'])}], "
                        f"{r[f'{k}_rel_change'] * 100:+.1f}%, "
                        f"p={'–' if not math.isfinite(p) else f'{p:.2g}'}"
                    )
                out.append("| " + " | ".join(cells) + " |")
    for filt in cfg0.filters:
        diag = [(rr.config.robot, rr.grr_diagnostics[filt]) for rr in replays
                if filt in rr.grr_diagnostics]  # fmt: skip
        if not diag:
            continue
        out += [
            "",
            f"## Why GRR selects (or not) — {filt}, run {cfg0.frame_run} of each robot",
            "",
            "| measure | " + " | ".join(f"robot {r}" for r, _ in diag) + " |",
            "|---|" + "---|" * len(diag),
        ]
        for key, label in _DIAG_LABELS:
            out.append(
                f"| {label} | " + " | ".join(_diag_value(key, d[key]) for _, d in diag) + " |"
            )
    out += ["", "## Per robot", ""]
    out += [f"- robot {rr.config.robot}: [{_rel(rr)}]({_rel(rr)})" for rr in replays]
    return "\n".join(out) + "\n"


def _rel(rr: RobotReplay) -> str:
    return f"robot{rr.config.robot}/summary.md"


# --------------------------------------------------------------------------- figures, TUM


def _ellipse(mean: FloatArray, cov: FloatArray, k2: float, n: int = 48) -> FloatArray:
    """``(n, 2)`` points of the ellipse ``(x - m)^T C^-1 (x - m) = k2``."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.clip(vals, 0.0, None)
    a = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    pts: FloatArray = mean + (circle * np.sqrt(k2 * vals)) @ vecs.T
    return pts


def path_figures(
    config: ReplayConfig, trace: Trace, result: StudyResult, dr: Record, out_dir: Path
) -> list[str]:
    """``path_<resampler>.png`` (``path_<resampler>_<filter>`` with several filters): the frame
    run's estimated path against Vicon and dead reckoning, the final landmark estimates with
    their 95 % covariance ellipses, and the landmark ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grr_env.study.plots import COLORS

    names: list[str] = []
    truth = np.asarray(trace.true_poses, dtype=np.float64)
    lm_true = trace.landmarks
    multi = len(config.filters) > 1
    for filt in config.filters:
        for res in config.resamplers:
            rec = result.records[(filt, res)][config.frame_run]
            est = np.asarray(rec["pose_mean"])
            fig, ax = plt.subplots(figsize=(7, 7))
            ax.plot(truth[:, 0], truth[:, 1], color="k", lw=1.0, label="Vicon (true)")
            drp = np.asarray(dr["pose_mean"])
            ax.plot(drp[:, 0], drp[:, 1], color="0.6", lw=0.8, ls="--", label="dead reckoning")
            color = COLORS.get(res, "tab:blue")
            rms = metrics.run_rms(np.asarray(rec["pose_error"]))
            label = f"{res.upper()} estimate (run {config.frame_run}, RMS {rms:.2f} m)"
            ax.plot(est[:, 0], est[:, 1], color=color, lw=1.0, label=label)
            if lm_true is not None:
                ok = np.isfinite(lm_true[:, 0])
                ax.scatter(lm_true[ok, 0], lm_true[ok, 1], marker="s", s=40, facecolors="none",
                           edgecolors="k", label="landmarks (true)", zorder=4)  # fmt: skip
            if "final_landmark_means" in rec:
                mu = np.asarray(rec["final_landmark_means"])
                cov = np.asarray(rec["final_landmark_covs"])
                seen = np.asarray(rec["final_seen"], dtype=bool) & np.isfinite(mu[:, 0])
                semi = [
                    float(np.sqrt(_CHI2_2_95 * max(np.linalg.eigvalsh(cov[j])[-1], 0.0)))
                    for j in np.flatnonzero(seen)
                ]
                size = f", median major semi-axis {np.median(semi) * 100:.1f} cm" if semi else ""
                ax.scatter(mu[seen, 0], mu[seen, 1], marker="+", s=60, color=color,
                           label=f"landmarks (estimate), 95% ellipses{size}",
                           zorder=5)  # fmt: skip
                for j in np.flatnonzero(seen):
                    e = _ellipse(mu[j], cov[j], _CHI2_2_95)
                    ax.plot(e[:, 0], e[:, 1], color=color, lw=0.8)
                    if lm_true is not None and np.isfinite(lm_true[j, 0]):
                        ax.plot([mu[j, 0], lm_true[j, 0]], [mu[j, 1], lm_true[j, 1]],
                                color=color, lw=0.5, ls=":")  # fmt: skip
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title(
                f"{trace.meta.get('dataset', '')} robot {config.robot}: {filt} + "
                f"{res.upper()}, {config.particles} particles",
                fontsize=10,
            )
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
            fig.tight_layout()
            name = f"path_{res}" + (f"_{filt}" if multi else "") + ".png"
            out_dir.mkdir(parents=True, exist_ok=True)
            fig.savefig(out_dir / name, dpi=110)
            plt.close(fig)
            names.append(name)
    return names


def export_tum(trace: Trace, result: StudyResult, dr: Record, out_dir: Path) -> list[str]:
    """TUM files of the true, dead-reckoned and every run's estimated trajectory, all at the
    step end times (``trace_timestamps(trace)[1:]``), so evo's APE on a pair equals the run's
    RMS pose error. Returns the file names written."""
    from grr_env.tum import trace_timestamps, write_tum

    out_dir.mkdir(parents=True, exist_ok=True)
    truth = np.asarray(trace.true_poses, dtype=np.float64)[1:]
    stamps = trace_timestamps(trace)[1:]
    names = []
    t_dr = np.asarray(dr["pose_mean"]).shape[0]
    write_tum(out_dir / "true.tum", stamps[:t_dr], truth[:t_dr])
    write_tum(out_dir / "dead_reckoning.tum", stamps[:t_dr], np.asarray(dr["pose_mean"]))
    names += ["true.tum", "dead_reckoning.tum"]
    for (filt, res), recs in result.records.items():
        for i, rec in enumerate(recs):
            est = np.asarray(rec["pose_mean"])
            ok = np.isfinite(est).all(axis=1)  # a diverged run stops early
            name = f"{filt}_{res}_r{i:04d}.tum"
            write_tum(out_dir / name, stamps[: est.shape[0]][ok], est[ok])
            names.append(name)
    return names


# --------------------------------------------------------------------------- CLI










def register(subparsers: Any) -> None:
    """Add the ``replay`` sub-command to the ``grr-slam`` parser."""
    p = subparsers.add_parser(
        "replay",
        help="RSR vs GRR (and others) over an MRCLAM dataset against Vicon ground truth",
        description=(
            "Replay the filters over a recorded MRCLAM log, several filter seeds per "
            "resampler, scored against Vicon ground truth with the comparison harness's "
            "metrics and paired statistics; resumable. Example: grr-slam replay --dataset "
            "../shared/data/mrclam/MRCLAM_Dataset7 --robot all --runs 10 --downsample 10 "
            "--out results/mrclam"
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--dataset", required=True, metavar="DIR", help="MRCLAM dataset directory")
    p.add_argument(
        "--robot", default="1", help="robot number 1-5, a range (1-5), a list (1,3) or 'all'"
    )
    p.add_argument(
        "--resamplers",
        type=name_list,
        default=("rsr", "grr"),
        help="resampler names, comma-separated; rsr (else the first) is the paired baseline",
    )
    p.add_argument(
        "--filter",
        "--filters",
        dest="filters",
        type=name_list,
        default=("fastslam2",),
        help="filter name(s), comma-separated",
    )
    p.add_argument("--particles", type=positive_int, default=50, help="particles N")
    p.add_argument("--runs", type=positive_int, default=10, help="filter seeds per resampler")
    p.add_argument("--seed", type=non_negative_int, default=0, help="study seed")
    p.add_argument(
        "--downsample",
        type=positive_int,
        default=1,
        help="odometry intervals per filter step (logs at ~67 Hz; docs/results/mrclam.md: 10)",
    )
    p.add_argument(
        "--t-start", type=float, default=None, help="window start [s] from the log start"
    )
    p.add_argument(
        "--t-end", type=positive_float, default=None, help="window end [s] from the log start"
    )
    p.add_argument(
        "--noise",
        choices=NOISE_MODES,
        default="default",
        help="default: robot-1 estimates of grr_env.mrclam for every robot; estimate: "
        "estimated on the replayed robot",
    )
    p.add_argument("--workers", type=positive_int, default=1, help="local worker processes")
    p.add_argument(
        "--out", default="results/replay", metavar="DIR", help="output folder (resumable)"
    )
    p.add_argument("--tum", action="store_true", help="export trajectories in TUM format")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument(
        "--bootstrap", type=positive_int, default=10_000, help="bootstrap resamples (>= 100)"
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar (default: only on a terminal)",
    )
    p.set_defaults(func=lambda args: run(args, p))


def build_configs(args: argparse.Namespace) -> list[ReplayConfig]:
    """One :class:`ReplayConfig` per requested robot (``ValueError`` / ``FileNotFoundError``
    naming the problem)."""
    dataset = Path(args.dataset)
    if not dataset.is_dir():
        raise FileNotFoundError(f"no such dataset directory: {dataset}")
    robots = parse_robots(args.robot)
    for robot in robots:
        odo = dataset / f"Robot{robot}_Odometry.dat"
        if not odo.is_file():
            raise FileNotFoundError(f"robot {robot}: no {odo.name} in {dataset}")
    if args.t_start is not None and not math.isfinite(args.t_start):
        raise ValueError(f"--t-start must be a finite number of seconds, got {args.t_start}")
    configs = [
        ReplayConfig(
            filters=args.filters,
            resamplers=args.resamplers,
            particles=args.particles,
            runs=args.runs,
            seed=args.seed,
            dataset=str(dataset.resolve()),
            robot=robot,
            downsample=args.downsample,
            t_start=args.t_start,
            t_end=args.t_end,
            noise=args.noise,
        )
        for robot in robots
    ]
    for cfg in configs:
        cfg.validate_names()
    return configs


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Execute ``grr-slam replay``."""
    if args.bootstrap < 100:
        parser.error(f"--bootstrap must be >= 100, got {args.bootstrap}")
    try:
        configs = build_configs(args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        parser.error(str(exc))
    analysis = Analysis(n_boot=args.bootstrap)
    out = Path(args.out)
    multi = len(configs) > 1
    replays = []
    for cfg in configs:
        robot_dir = out / f"robot{cfg.robot}" if multi else out
        rr = replay_robot(
            cfg, robot_dir, analysis=analysis, workers=args.workers, progress=args.progress,
            plots=not args.no_plots, tum=args.tum,
        )  # fmt: skip
        replays.append(rr)
        _print_robot(rr)
    if multi:
        rows = combined_rows(replays, n_boot=args.bootstrap)
        command = "grr-slam " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["replay"] else ""
        atomic_write_text(out / "summary.csv", combined_csv(rows))
        atomic_write_text(out / "summary.md", combined_markdown(replays, rows, command))
        print(f"replay: {len(replays)} robots -> {out / 'summary.md'}")
    return 0


def _print_robot(rr: RobotReplay) -> None:
    total = sum(len(v) for v in rr.result.records.values())
    cfg = rr.config
    print(f"replay robot {cfg.robot}: {total} runs ({rr.result.n_run_now} new) -> {rr.summary_md}")
    for filt in cfg.filters:
        parts = []
        for res in cfg.resamplers:
            med = _q(rr.per_run[(filt, res)]["rms_pose_error"])[0]
            parts.append(f"{res} {med:.3f} m")
        dr = rr.dr_values.get("rms_pose_error", float("nan"))
        print(f"  {filt} median pose RMS: {', '.join(parts)}; dead reckoning {dr:.3f} m")
