"""The replay runner: the filters over one robot's recorded log, with the comparison harness.

The comparison harness (:mod:`grr_env.study`) runs filters × resamplers × seeds on *simulated*
traces; a replay runs them on one *recorded* trace. The data are fixed, so the runs of a replay
differ only in the filter's seed — run ``i`` uses the filter seed of
:func:`grr_env.study.config.run_seeds` ``(seed, i)``, the same for every resampler — and the
harness's paired statistics (GRR − RSR over seeds) apply unchanged. Everything else is the
harness's, composed through its public functions:

* :class:`ReplayConfig` is a :class:`~grr_env.study.config.StudyConfig` whose configuration hash
  covers the *content* of the loaded trace (controls, observations, ground truth, noise model:
  :func:`trace_fingerprint`) instead of a simulated world;
* :func:`replay_seed` is the harness's seed task (``run_study(task_fn=...)``): it loads the
  trace (cached per process) and calls :func:`grr_env.study.runner.replay`, so records, metrics,
  atomic storage and resuming are the harness's;
* summaries and figures: :mod:`grr_env.replay.report`.

From a log to a trace, for every format: the format's reader (:mod:`grr_env.replay.mrclam`,
:mod:`grr_env.replay.csv`) gives a :class:`~grr_env.replay.log.Log`;
:func:`~grr_env.replay.log.clean_log` applies the physical limits;
:func:`~grr_env.replay.log.log_to_trace` makes the steps; the noise model
(:mod:`grr_env.replay.noise`: ``self`` by default, ``vicon`` / ``default`` oracles) is resolved
once per robot (:func:`resolve_noise`, cached in the output folder as
``noise_<fingerprint>.json``) and frozen into the configuration, so worker processes do not
repeat the self-calibration.

Robust updates (:mod:`grr_env.replay.robust`): with ``gate`` set, each filter is wrapped so
sightings failing a χ² innovation test are not fused; the rejections are counted per run
(record key ``gate_rejected``) and reported.

Divergence: a run whose filter diverged (record ``diverged_at >= 0``) is an outcome, not a number
(:mod:`grr_env.replay.report` flags it and reports no RMS for it); the CLI exits 3 when every run
of a robot diverged.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env import metrics
from grr_env.replay.log import DEFAULT_ASSIGNMENT, Limits, Log, clean_log, log_to_trace
from grr_env.replay.noise import (
    CALIB_PARTICLES,
    NOISE_MODES,
    RANGE_MODELS,
    NoiseModel,
    default_model,
    vicon_model,
)
from grr_env.replay.report import robot_markdown
from grr_env.study.aggregate import METRICS_BY_NAME, Analysis, Row, per_run_values, summarize
from grr_env.study.config import RECORD_VERSION, StudyConfig, run_seeds
from grr_env.study.report import rows_to_csv
from grr_env.study.runner import SeedTask, StudyResult, replay, run_study
from grr_env.study.store import Record, atomic_write_text
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]

#: Bumped when the replay-specific content of a record (the final-pass keys) changes meaning.
REPLAY_VERSION: int = 2
#: Log formats of ``--format``.
FORMATS: tuple[str, ...] = ("mrclam", "csv")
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


# --------------------------------------------------------------------------- configuration


def _check_int(name: str, value: object, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < lo:
        raise ValueError(f"{name} must be >= {lo}, got {value}")
    return int(value)


@dataclass(frozen=True)
class ReplayConfig(StudyConfig):
    """A replay of one robot's log: the harness's study fields plus the data source.

    The inherited ``world``, ``route`` and ``sim`` fields are unused. ``runs`` is the number of
    filter seeds; ``seed`` the study seed they derive from.

    Attributes:
        dataset: dataset directory (MRCLAM: e.g. ``.../MRCLAM_Dataset7``; csv: the log's folder).
        format: ``"mrclam"`` or ``"csv"`` (:mod:`grr_env.replay.csv`).
        robot: robot number (MRCLAM 1-5; csv: 1, the folder holds one robot).
        downsample: odometry intervals merged per filter step.
        t_start, t_end: time window [s] from the robot's first odometry sample (``None``: all).
        noise: ``"self"`` (from the log alone), ``"vicon"`` or ``"default"`` (oracles).
        range_noise: ``"proportional"`` (range sigma = a constant times the range, estimated by
            the self-calibration) or ``"constant"``; only with ``noise="self"`` (the oracles
            fit one range sigma).
        noise_label: replaces the noise model's source text (e.g. for a ``noise_model`` given
            from elsewhere: the leave-one-robot-out check of ``docs/results/mrclam_loro.py``).
        noise_model: the resolved noise ``(v_psd, omega_psd, range_sigma, bearing_sigma)``
            (:func:`resolve_noise` fills it in; ``None``: not resolved yet).
        calib_steps, calib_particles, calib_sweeps: the self-calibration's budget
            (:func:`grr_env.replay.noise.calibrate_self`).
        assign: how sightings attach to steps (:data:`grr_env.replay.log.OBS_ASSIGNMENTS`;
            ``"exact"``, the default, cuts the steps at the sighting times).
        max_speed, max_turn_rate, max_range, arena_margin, strict: :class:`Limits`.
        gap_factor: steps longer than this many median steps are cut (timing gaps).
        gate: χ² probability of the innovation gate (e.g. 0.999), ``None``: no gate.
        outlier_inflation: with the gate, a rejected sighting is fused with its noise inflated
            so that it sits on the gate boundary (a heavy-tailed, Huber-like update) instead of
            dropped.
    """

    dataset: str = ""
    format: str = "mrclam"
    robot: int = 1
    downsample: int = 1
    t_start: float | None = None
    t_end: float | None = None
    noise: str = "self"
    noise_model: tuple[float, float, float, float] | None = None
    calib_steps: int = 1500
    calib_particles: int = CALIB_PARTICLES
    calib_sweeps: int = 2
    assign: str = DEFAULT_ASSIGNMENT
    max_speed: float = Limits.max_speed
    max_turn_rate: float = Limits.max_turn_rate
    max_range: float = Limits.max_range
    arena_margin: float = Limits.arena_margin
    strict: bool = False
    gap_factor: float | None = 3.0
    gate: float | None = None
    outlier_inflation: bool = False
    range_noise: str = "proportional"
    noise_label: str = ""

    @property
    def effective_range_noise(self) -> str:
        """``range_noise`` for ``noise="self"``; the oracles are fitted with one range sigma."""
        return self.range_noise if self.noise == "self" else "constant"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.dataset:
            raise ValueError("dataset: a dataset directory is needed")
        if self.format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        robot = _check_int("robot", self.robot, 1)
        if self.format == "mrclam" and robot not in (1, 2, 3, 4, 5):
            raise ValueError(f"robot must be one of 1-5 (MRCLAM has five robots), got {robot}")
        _check_int("downsample", self.downsample, 1)
        _check_int("calib_steps", self.calib_steps, 10)
        _check_int("calib_particles", self.calib_particles, 1)
        _check_int("calib_sweeps", self.calib_sweeps, 1)
        if self.noise not in NOISE_MODES:
            raise ValueError(f"noise must be one of {', '.join(NOISE_MODES)}, got {self.noise!r}")
        if self.gate is not None and not 0.0 < float(self.gate) < 1.0:
            raise ValueError(f"gate must be a probability in (0, 1), got {self.gate!r}")
        if self.range_noise not in RANGE_MODELS:
            raise ValueError(
                f"range_noise must be one of {', '.join(RANGE_MODELS)}, got {self.range_noise!r}"
            )
        if self.outlier_inflation and self.gate is None:
            raise ValueError("outlier_inflation needs a gate")
        self.limits()

    def limits(self) -> Limits:
        """The physical limits of the rows (:class:`Limits`)."""
        return Limits(self.max_speed, self.max_turn_rate, self.max_range, self.arena_margin,
                      self.strict)  # fmt: skip

    def validate_names(self) -> None:
        """Check the dataset directory, filter and resampler names (errors list valid ones)."""
        if not Path(self.dataset).is_dir():
            raise FileNotFoundError(f"no such dataset directory: {self.dataset}")
        self.validate_filters()

    def key_dict(self) -> dict[str, Any]:
        """What the configuration hash covers: the trace's content and the filter settings."""
        if self.noise_model is None:
            raise ValueError("the noise model is not resolved yet (resolve_noise)")
        return {
            "record_version": RECORD_VERSION,
            "replay_version": REPLAY_VERSION,
            "source": self.format,
            "robot": int(self.robot),
            "noise": self.noise,
            "trace": trace_fingerprint(load_trace(self)),
            "seed": int(self.seed),
            "max_steps": self.max_steps,
            "particles": int(self.particles),
            "resample_threshold": self.resample_threshold,
            "frame_run": int(self.frame_run),
            "gate": self.gate,
            "outlier_inflation": bool(self.outlier_inflation),
            "range_noise": self.effective_range_noise,
            "noise_label": self.noise_label,
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description, without the unused simulation fields."""
        d = super().to_dict()
        for unused in ("world", "route", "sim"):
            d.pop(unused, None)
        return d

    @property
    def label(self) -> str:
        """``robot N`` (MRCLAM) or the log folder's name (csv)."""
        return f"robot {self.robot}" if self.format == "mrclam" else Path(self.dataset).name


def parse_robots(text: str) -> tuple[int, ...]:
    """Robot numbers of ``--robot``: ``"3"``, ``"all"``, ``"1-5"``, ``"1,3"`` (1-5 each)."""
    robots = (1, 2, 3, 4, 5)
    spec = text.strip().lower()
    if spec == "all":
        return robots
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
        bad = [n for n in nums if n not in robots]
        if bad:
            raise ValueError(f"robot must be one of 1-5 (MRCLAM has five robots), got {bad[0]}")
        out += [n for n in nums if n not in out]
    return tuple(out)


# --------------------------------------------------------------------------- the trace


@functools.lru_cache(maxsize=8)
def _load_log_cached(fmt: str, dataset: str, robot: int, limits: Limits) -> Log:
    if fmt == "mrclam":
        from grr_env.replay.mrclam import read_log

        raw = read_log(dataset, robot)
    else:
        from grr_env.replay.csv import read_csv_log

        raw = read_csv_log(dataset)
    return clean_log(raw, limits)


def load_log(config: ReplayConfig) -> Log:
    """The cleaned log ``config`` replays (cached per process)."""
    return _load_log_cached(config.format, str(Path(config.dataset).resolve()),
                            int(config.robot), config.limits())  # fmt: skip


@functools.lru_cache(maxsize=8)
def _base_trace_cached(
    fmt: str, dataset: str, robot: int, limits: Limits, t_start: float | None,
    t_end: float | None, downsample: int, assign: str, gap_factor: float | None,
) -> Trace:  # fmt: skip
    return log_to_trace(
        _load_log_cached(fmt, dataset, robot, limits), t_start=t_start, t_end=t_end,
        downsample=downsample, assign=assign, gap_factor=gap_factor,
    )  # fmt: skip


def base_trace(config: ReplayConfig) -> Trace:
    """The trace with the default noise model (before :func:`resolve_noise`)."""
    return _base_trace_cached(
        config.format, str(Path(config.dataset).resolve()), int(config.robot), config.limits(),
        config.t_start, config.t_end, int(config.downsample), config.assign, config.gap_factor,
    )  # fmt: skip


def noise_of(config: ReplayConfig) -> NoiseModel:
    """The resolved :class:`NoiseModel` of ``config`` (its source text from ``noise``)."""
    if config.noise_model is None:
        raise ValueError("the noise model is not resolved yet (resolve_noise)")
    source = {
        "self": "estimated from the log alone (log-evidence maximisation, grr_env.replay.noise)",
        "vicon": f"Vicon fit on {config.label} (oracle: uses ground truth)",
        "default": default_model().source,
    }[config.noise]
    if config.noise_label:
        source = config.noise_label
    return NoiseModel(
        *config.noise_model, source=source, oracle=config.noise != "self",
        range_proportional=config.effective_range_noise == "proportional",
    )  # fmt: skip


def load_trace(config: ReplayConfig) -> Trace:
    """The trace ``config`` replays: :func:`base_trace` with the resolved noise model."""
    return noise_of(config).apply(base_trace(config))


def resolve_noise(config: ReplayConfig, cache_dir: str | Path | None = None) -> ReplayConfig:
    """``config`` with ``noise_model`` filled in (computed, or read from ``cache_dir``).

    ``self``: :func:`grr_env.replay.noise.calibrate_self` on the trace (seeded by the study
    seed); ``vicon``: :func:`grr_env.replay.noise.vicon_model`; ``default``: the constants.
    The self-calibration's result is cached as ``cache_dir/noise_<key>.json``, the key
    covering the trace and the calibration's settings.
    """
    if config.noise_model is not None:
        return config
    if config.noise == "default":
        m = default_model()
    elif config.noise == "vicon":
        m = vicon_model(load_log(config), config.label)
    else:
        from grr_env.replay.noise import calibrate_self

        trace = base_trace(config)
        key = hashlib.sha256(json.dumps([
            trace_fingerprint(trace), config.calib_steps, config.calib_particles,
            config.calib_sweeps, int(config.seed), config.effective_range_noise, "selfcal-1",
        ]).encode()).hexdigest()[:16]  # fmt: skip
        path = Path(cache_dir) / f"noise_{key}.json" if cache_dir is not None else None
        if path is not None and path.is_file():
            d = json.loads(path.read_text())
            m = NoiseModel(d["v_psd"], d["omega_psd"], d["range_sigma"], d["bearing_sigma"])
        else:
            m = calibrate_self(
                trace, max_steps=config.calib_steps, particles=config.calib_particles,
                sweeps=config.calib_sweeps, seed=int(config.seed),
                range_proportional=config.effective_range_noise == "proportional",
            )  # fmt: skip
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_text(path, json.dumps(
                    {"v_psd": m.v_psd, "omega_psd": m.omega_psd, "range_sigma": m.range_sigma,
                     "bearing_sigma": m.bearing_sigma, "details": m.details}, indent=1,
                ))  # fmt: skip
    values = (m.v_psd, m.omega_psd, m.range_sigma, m.bearing_sigma)
    return dataclasses.replace(config, noise_model=tuple(float(v) for v in values))  # type: ignore[arg-type]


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
    from grr_env.replay.robust import filter_factory

    t_steps = len(trace) if config.max_steps is None else min(len(trace), config.max_steps)
    params = config.params_for(resampler)
    make, _ = filter_factory(config, trace)
    flt = make(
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
    from grr_env.replay.robust import registered_filter

    for filter_name, resampler, key in task.combos:
        with registered_filter(filter_name, config, trace) as (name, stats):
            rec = replay(trace, config, name, resampler, filter_seed, keep_frame=frame)
        rec["run_index"] = np.asarray(task.run_index)
        rec.update(stats.record())
        if frame:
            rec.update(final_pass(trace, config, filter_name, resampler, filter_seed))
        out.append((key, rec))
    return out


# --------------------------------------------------------------------------- dead reckoning


def dead_reckoning_record(trace: Trace) -> Record:
    """Odometry-only baseline, as a record with the harness's keys (module docstring).

    * ``pose_mean`` ``(T, 3)``: :func:`grr_env.simulate.dead_reckoning` after each step;
    * ``pose_cov`` ``(T, 3, 3)``: ``P' = Gx P Gx^T + Gu Q Gu^T`` from ``P = 0`` with the
      trace's control covariance ``Q`` (the filters' own: ``diag(psd) / dt`` per step on a
      trace cut at its sighting times), Jacobians at the dead-reckoned pose;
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
    psd = trace.model.get("control_psd")
    per_step = psd is not None and trace.meta.get("obs_assignment") == "exact"
    wheelbase = float(trace.model.get("wheelbase", 1.0))
    cov = np.zeros((t_steps, 3, 3))
    p = np.zeros((3, 3))
    for t in range(t_steps):
        if per_step:  # steps of uneven length: Q = diag(psd) / dt, as the replayed filters
            q = np.diag(np.asarray(psd, dtype=np.float64) / float(trace.dt[t]))
        gx, gu = jacobians(
            trace.motion_model, poses[t], trace.controls[t], float(trace.dt[t]), wheelbase
        )
        with np.errstate(over="ignore", invalid="ignore"):  # absurd odometry: inf/NaN, reported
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
    diverged: dict[tuple[str, str], list[int]] = dataclasses.field(default_factory=dict)
    gate_rejected: dict[tuple[str, str], FloatArray] = dataclasses.field(default_factory=dict)

    @property
    def all_diverged(self) -> bool:
        """Every run of some (filter, resampler) diverged."""
        return any(
            len(bad) == len(self.result.records[c]) and bad for c, bad in self.diverged.items()
        )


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


def diverged_runs(records: dict[tuple[str, str], list[Record]]) -> dict[tuple[str, str], list[int]]:
    """Run indices whose filter diverged (``diverged_at >= 0``), per (filter, resampler)."""
    return {
        combo: [i for i, r in enumerate(recs) if int(np.asarray(r["diverged_at"])) >= 0]
        for combo, recs in records.items()
    }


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
    """Run (or resume) ``config`` into ``out_dir``; write its summaries, figures, TUM files.

    The noise model is resolved first (:func:`resolve_noise`, cached in ``out_dir``). Runs whose
    filter diverged keep their records but their metrics are NaN in ``per_run`` (an outcome,
    not a number: :attr:`RobotReplay.diverged` lists them).
    """
    from grr_env.replay.report import export_tum, path_figures

    a = analysis or Analysis()
    config.validate_names()
    out = Path(out_dir)
    config = resolve_noise(config, out)
    trace = load_trace(config)
    result = run_study(config, out, workers=workers, progress=progress, task_fn=replay_seed)
    rows = summarize(config, result.records, a)
    dr = dead_reckoning_record(_cut(trace, config.max_steps))
    rows += dead_reckoning_rows(dr, a)
    dr_values = {r.metric: r.mean for r in rows if r.filter == DEAD_RECKONING}
    diverged = diverged_runs(result.records)
    per_run = {c: per_run_values(recs, a) for c, recs in result.records.items()}
    for combo, bad in diverged.items():
        for values in per_run[combo].values():
            if values.shape and bad:
                values[np.asarray(bad, dtype=np.intp)] = np.nan
    gate = {
        c: np.array([float(np.asarray(r.get("gate_rejected", np.nan))) for r in recs])
        for c, recs in result.records.items()
    }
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
    rr = RobotReplay(
        config, trace, result, rows, per_run, dr, dr_values, diags, csv_path, md_path,
        figures, tum_files, diverged, gate,
    )  # fmt: skip
    from grr_env.replay.report import robot_csv_rows

    atomic_write_text(csv_path, rows_to_csv(rows + robot_csv_rows(rr)))
    atomic_write_text(md_path, robot_markdown(rr, a))
    return rr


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
