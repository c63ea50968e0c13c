"""Noise models of a replay: estimated from the log alone, or fitted to ground truth (oracle).

A :class:`NoiseModel` is four numbers: white-noise spectral densities of the odometry
(``v_psd`` [(m/s)^2 s], ``omega_psd`` [(rad/s)^2 s]; a filter step of ``dt`` seconds gets the
control covariance ``diag(psd) / dt``, so the variance of the integrated distance and heading
does not depend on how the log is cut into steps) and the range/bearing standard deviations
(``range_sigma`` [m], ``bearing_sigma`` [rad]). Three sources (``--noise``):

``self`` (default) — :func:`calibrate_self`, from the log alone, no ground truth.
    Maximum likelihood by the particle filter's own estimate of the log evidence,
    ``log p(z_1:T | u_1:T, theta) = sum_t log p(z_t | z_1:t-1, u, theta)``: each FastSLAM step
    reports ``Belief.diagnostics["log_evidence"]``, the log of the weighted mean of the weight
    increments, and their sum over the steps is the standard SMC estimate of the log-likelihood
    of the noise parameters ``theta`` (Kantas, Doucet, Singh, Maciejowski & Chopin 2015, "On
    particle methods for parameter estimation in state-space models", Statistical Science 30(3),
    sec. 3: likelihood maximisation with common random numbers). Search: coordinate ascent over
    the four log-scales, a golden-section search per coordinate on the bracket
    :data:`SEARCH_RANGE` (ranges of 2.5-4 decades of sigma, generic for ground robots with a
    range-bearing sensor, not fitted to a data set), ``sweeps`` passes (default 2), each
    evaluation one filter run with fixed common random numbers (one seed) so the objective is a
    deterministic function of ``theta``. Cost: ``1 + sweeps * 4 * iterations`` filter runs over a
    subsample — the first ``max_steps`` steps (default 1,500) of the trace — with
    ``particles`` (default :data:`CALIB_PARTICLES`, 128) FastSLAM 2.0 particles and systematic
    resampling when the ESS falls below half (lower-variance evidence than resampling every
    step); about 81 runs of 1,500 steps (``benchmarks/bench_replay.py`` measures it against a
    plain replay). The particle count sets the Monte Carlo error of the evidence, and with it how
    far the estimate moves with the calibration's seed: on MRCLAM Dataset 7, four calibration
    seeds gave pooled replay errors 0.61-0.88 m with 32 particles and 0.71-0.79 m with 128, at
    the same mean (``docs/results/mrclam.md``, round 20). Precision: golden-section stops when
    the bracket is below ``xtol`` (default 0.1) in natural-log units, ±5 % in sigma.
``vicon`` — :func:`fit_vicon`, an **oracle**: robust residuals of the commands and sightings
    against the ground truth of the replayed robot. Only possible where ground truth exists; a
    result with it is not a result a user without motion capture could get.
``default`` — the constants below, measured once with :func:`fit_vicon` on MRCLAM Dataset 7
    robot 1 (also an oracle, of one robot, applied to every log).

Biases are not estimated or corrected by any of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from filters.motion import wrap_angle
from grr_env.replay.log import Log, interpolate_poses
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]

# --- the default model (measured with fit_vicon on MRCLAM Dataset 7, robot 1) ------------------
#: Window [s] over which commanded and Vicon-derived velocities are compared. Below ~0.3 s the
#: differentiated Vicon poses dominate the residual. Robot 1's white-noise-equivalent densities
#: ``sigma^2 * window`` at windows of 0.5 / 1 / 2 s: v 3.9e-5 / 9.3e-5 / 1.5e-4 (m/s)^2 s (the v
#: error is a slowly varying bias more than white noise), omega 3.5e-4 / 4.1e-4 / 5.0e-4
#: (rad/s)^2 s (close to white). 1 s is about the time between landmark sightings.
NOISE_WINDOW_S: float = 1.0
#: Robot 1, 1-s windows (893 of them): median residual (command - Vicon) and 1.4826 * MAD.
#: The omega residual is heavy-tailed (3.8% beyond 5 robust sigmas, turning transients).
ODOMETRY_V_BIAS: float = 0.00235  # m/s
ODOMETRY_V_SIGMA: float = 0.00966  # m/s
ODOMETRY_OMEGA_BIAS: float = 0.00242  # rad/s
ODOMETRY_OMEGA_SIGMA: float = 0.02033  # rad/s
ODOMETRY_V_PSD: float = ODOMETRY_V_SIGMA**2 * NOISE_WINDOW_S
ODOMETRY_OMEGA_PSD: float = ODOMETRY_OMEGA_SIGMA**2 * NOISE_WINDOW_S
#: Robot 1 landmark sightings (2,578) against Vicon: median residual and 1.4826 * MAD; 4.0% of
#: the range residuals lie beyond 5 robust sigmas. The other robots of Dataset 7 measure range
#: sigmas of 0.18 / 0.11 / 0.18 / 0.13 m and bearing sigmas of 0.008 / 0.007 / 0.011 / 0.006 rad
#: (robots 2-5): robot 1's camera ranges best, so these defaults are optimistic in range elsewhere.
RANGE_BIAS: float = 0.04441  # m
RANGE_SIGMA: float = 0.06674  # m
BEARING_BIAS: float = -0.00089  # rad
BEARING_SIGMA: float = 0.01842  # rad
#: Default observation covariance ``diag(range_sigma^2 [m^2], bearing_sigma^2 [rad^2])``.
DEFAULT_OBS_COV: FloatArray = np.diag([RANGE_SIGMA**2, BEARING_SIGMA**2])

#: Residuals farther than this many robust sigmas from the median count as outliers.
OUTLIER_SIGMAS: float = 5.0
_MAD_TO_SIGMA: float = 1.4826

#: Range noise models: one sigma for every range, or a sigma proportional to the range (the
#: MRCLAM cameras: ``docs/results/mrclam_range_noise.png``, robust sigma about 2-4 % of the range
#: on every robot of Dataset 7, measured against Vicon).
RANGE_MODELS: tuple[str, ...] = ("proportional", "constant")
#: Self-calibration bracket of the range sigma per metre when range-proportional.
PROPORTIONAL_RANGE: tuple[float, float] = (1e-3, 0.3)
#: Particles of the self-calibration's filter runs (module docstring: its Monte Carlo error).
CALIB_PARTICLES: int = 128
#: Noise sources of ``--noise`` (module docstring).
NOISE_MODES: tuple[str, ...] = ("self", "vicon", "default")
#: Parameters of a :class:`NoiseModel`, in the order of the self-calibration's coordinates.
PARAMS: tuple[str, ...] = ("v_sigma", "omega_sigma", "range_sigma", "bearing_sigma")
#: Self-calibration brackets of the four standard deviations: ``v_sigma`` [m/s sqrt(s)] and
#: ``omega_sigma`` [rad/s sqrt(s)] (square roots of the spectral densities), ``range_sigma`` [m],
#: ``bearing_sigma`` [rad].
SEARCH_RANGE: dict[str, tuple[float, float]] = {
    "v_sigma": (1e-3, 0.5),
    "omega_sigma": (1e-3, 1.0),
    "range_sigma": (5e-3, 1.0),
    "bearing_sigma": (1e-3, 0.3),
}


@dataclass(frozen=True)
class NoiseModel:
    """Odometry and range/bearing noise (module docstring).

    Attributes:
        v_psd: forward-speed spectral density [(m/s)^2 s].
        omega_psd: turn-rate spectral density [(rad/s)^2 s].
        range_sigma: range standard deviation [m].
        bearing_sigma: bearing standard deviation [rad].
        source: where the numbers come from (reported beside every result).
        oracle: they were fitted to ground truth.
        details: the estimator's own numbers (JSON-able).
        range_proportional: ``range_sigma`` is per metre of range (dimensionless): a sighting at
            range ``r`` has standard deviation ``range_sigma * r`` (:data:`RANGE_MODELS`).
    """

    v_psd: float
    omega_psd: float
    range_sigma: float
    bearing_sigma: float
    source: str = ""
    oracle: bool = False
    details: dict[str, Any] | None = None
    range_proportional: bool = False

    def __post_init__(self) -> None:
        for name in ("v_psd", "omega_psd", "range_sigma", "bearing_sigma"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")

    def control_cov(self, dt: float) -> FloatArray:
        """Control covariance ``(2, 2)`` [(m/s)^2, (rad/s)^2] of a step of ``dt`` seconds."""
        if not np.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        return np.diag([self.v_psd, self.omega_psd]) / float(dt)

    def obs_cov(self, at_range: float = 1.0) -> FloatArray:
        """Observation covariance ``diag(range sigma^2 [m^2], bearing_sigma^2 [rad^2])`` (range
        sigma ``range_sigma``, or ``range_sigma * at_range`` when range-proportional)."""
        r = self.range_sigma * (at_range if self.range_proportional else 1.0)
        return np.diag([r**2, self.bearing_sigma**2])

    def sigmas(self) -> dict[str, float]:
        """The four standard deviations of :data:`PARAMS`."""
        return {
            "v_sigma": math.sqrt(self.v_psd),
            "omega_sigma": math.sqrt(self.omega_psd),
            "range_sigma": self.range_sigma,
            "bearing_sigma": self.bearing_sigma,
        }

    @classmethod
    def from_sigmas(cls, s: dict[str, float], **kw: Any) -> NoiseModel:
        """The model with the four standard deviations ``s`` (keys :data:`PARAMS`)."""
        return cls(s["v_sigma"] ** 2, s["omega_sigma"] ** 2, s["range_sigma"],
                   s["bearing_sigma"], **kw)  # fmt: skip

    def apply(self, trace: Trace) -> Trace:
        """``trace`` with this model's covariances (control at the median step length)."""
        dt = float(np.median(trace.dt))
        r_med = float(np.median(trace.obs[:, 1])) if trace.obs.shape[0] else 1.0
        model = {
            **trace.model,
            "control_cov": self.control_cov(dt).tolist(),
            "obs_cov": self.obs_cov(r_med).tolist(),
            "control_psd": [self.v_psd, self.omega_psd],
            "noise_source": self.source,
            "noise_oracle": self.oracle,
            "range_noise": "proportional" if self.range_proportional else "constant",
            "range_sigma": self.range_sigma,
        }
        if self.details is not None:
            model["noise_estimate"] = self.details
        return replace(trace, model=model)


def default_model() -> NoiseModel:
    """The documented constants (Dataset 7 robot 1 Vicon fit, an oracle of one robot)."""
    return NoiseModel(
        ODOMETRY_V_PSD, ODOMETRY_OMEGA_PSD, RANGE_SIGMA, BEARING_SIGMA,
        source="MRCLAM Dataset 7 robot 1 Vicon fit (grr_env.replay.noise constants; oracle)",
        oracle=True,
    )  # fmt: skip


# --- the Vicon oracle -----------------------------------------------------------------------


def _robust(residual: FloatArray) -> tuple[float, float, float]:
    """(median, 1.4826 * MAD, fraction beyond OUTLIER_SIGMAS robust sigmas)."""
    med = float(np.median(residual))
    sigma = float(_MAD_TO_SIGMA * np.median(np.abs(residual - med)))
    outliers = float(np.mean(np.abs(residual - med) > OUTLIER_SIGMAS * sigma)) if sigma > 0 else 0.0
    return med, sigma, outliers


def windowed_velocities(
    log: Log, window: float = NOISE_WINDOW_S
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Commanded and true velocities over consecutive windows of ``window`` seconds of the log's
    overlap with its ground truth (an oracle): ``(commanded (W, 2) [m/s, rad/s], v_true (W,)
    [m/s], omega_true (W,) [rad/s])``. Commanded: the zero-order-hold integral of the odometry
    over each window / ``window``; true: the velocities that explain the ground-truth motion
    under the filter's mid-point unicycle model (``v = (dx cos m + dy sin m) / window``,
    ``omega = dtheta / window``, ``m`` the mid heading)."""
    if not np.isfinite(window) or window <= 0:
        raise ValueError(f"window must be a positive number of seconds, got {window!r}")
    if log.groundtruth is None:
        raise ValueError("windowed velocities need the robot's ground truth")
    odo, gt = log.odometry.rows, log.groundtruth.rows
    lo = max(odo[0, 0], gt[0, 0])
    hi = min(odo[-1, 0], gt[-1, 0])
    n_windows = int(np.floor((hi - lo) / window))
    if n_windows < 2:
        raise ValueError(f"fewer than 2 windows of {window} s with ground truth")
    edges = lo + window * np.arange(n_windows + 1)
    cum = np.zeros((odo.shape[0], 2))
    cum[1:] = np.cumsum(odo[:-1, 1:3] * np.diff(odo[:, 0])[:, None], axis=0)
    commanded = np.column_stack(
        [np.diff(np.interp(edges, odo[:, 0], cum[:, k])) / window for k in range(2)]
    )
    poses = interpolate_poses(gt, edges)
    dx = np.diff(poses[:, 0])
    dy = np.diff(poses[:, 1])
    dth = wrap_angle(np.diff(poses[:, 2]))
    mid = poses[:-1, 2] + 0.5 * dth
    return commanded, (dx * np.cos(mid) + dy * np.sin(mid)) / window, dth / window


def fit_vicon(log: Log, window: float = NOISE_WINDOW_S) -> dict[str, float]:
    """Odometry and range/bearing noise of one robot against its ground truth (an oracle).

    Odometry: the log's overlap with ground truth is cut into consecutive windows of ``window``
    seconds; the commanded average ``(v, omega)`` over each window (the zero-order-hold integral of
    the commands) is compared with the velocities that explain the ground-truth motion under the
    filter's mid-point unicycle model (``v = (dx cos m + dy sin m) / window``, ``omega =
    dtheta / window``, ``m`` the mid heading). Sightings: each landmark sighting is compared with
    the range and bearing from the interpolated ground-truth pose at its time to the landmark's
    ground truth. All statistics are robust: bias = median residual (measured - truth),
    sigma = 1.4826 * MAD, outlier fraction = share beyond :data:`OUTLIER_SIGMAS` sigmas.

    Returns a dict with ``window``, ``n_windows``, ``v_bias``, ``v_sigma`` [m/s], ``omega_bias``,
    ``omega_sigma`` [rad/s], ``v_psd`` [(m/s)^2 s], ``omega_psd`` [(rad/s)^2 s] (``sigma^2 *
    window``), ``n_sightings``, ``range_bias``, ``range_sigma`` [m], ``bearing_bias``,
    ``bearing_sigma`` [rad] and the ``*_outliers`` fractions.
    """
    if log.groundtruth is None or log.landmarks is None:
        raise ValueError("the Vicon fit needs ground truth of the robot and the landmarks")
    commanded, v_true, w_true = windowed_velocities(log, window)
    n_windows = commanded.shape[0]
    gt = log.groundtruth.rows
    v_bias, v_sigma, v_out = _robust(commanded[:, 0] - v_true)
    w_bias, w_sigma, w_out = _robust(commanded[:, 1] - w_true)

    sig = log.sightings.rows
    ids = sig[:, 1].astype(np.intp)
    ok = (sig[:, 0] >= gt[0, 0]) & (sig[:, 0] <= gt[-1, 0])
    ok[ok] &= np.isfinite(log.landmarks[ids[ok], 0])
    m = sig[ok]
    lm = log.landmarks[ids[ok]]
    p = interpolate_poses(gt, m[:, 0])
    rng = np.hypot(lm[:, 0] - p[:, 0], lm[:, 1] - p[:, 1])
    brg = wrap_angle(np.arctan2(lm[:, 1] - p[:, 1], lm[:, 0] - p[:, 0]) - p[:, 2])
    r_bias, r_sigma, r_out = _robust(m[:, 2] - rng)
    b_bias, b_sigma, b_out = _robust(wrap_angle(m[:, 3] - brg))
    return {
        "window": float(window),
        "n_windows": float(n_windows),
        "v_bias": v_bias,
        "v_sigma": v_sigma,
        "v_outliers": v_out,
        "omega_bias": w_bias,
        "omega_sigma": w_sigma,
        "omega_outliers": w_out,
        "v_psd": v_sigma**2 * window,
        "omega_psd": w_sigma**2 * window,
        "n_sightings": float(m.shape[0]),
        "range_bias": r_bias,
        "range_sigma": r_sigma,
        "range_outliers": r_out,
        "bearing_bias": b_bias,
        "bearing_sigma": b_sigma,
        "bearing_outliers": b_out,
    }


def vicon_model(log: Log, name: str = "") -> NoiseModel:
    """:func:`fit_vicon` on ``log`` as a :class:`NoiseModel` (labelled an oracle)."""
    est = fit_vicon(log)
    return NoiseModel(
        est["v_psd"], est["omega_psd"], est["range_sigma"], est["bearing_sigma"],
        source=f"Vicon fit on {name or 'the replayed robot'} (oracle: uses ground truth)",
        oracle=True, details=est,
    )  # fmt: skip


# --- from the log alone -------------------------------------------------------------------------

_GOLDEN: float = (math.sqrt(5.0) - 1.0) / 2.0


def golden_max(
    f: Callable[[float], float], lo: float, hi: float, xtol: float, x0: float | None = None,
    f0: float | None = None,
) -> tuple[float, float, int]:  # fmt: skip
    """Maximise ``f`` on ``[lo, hi]`` by golden-section search until the bracket is ``< xtol``.

    ``(x0, f0)``: a known point; returned if nothing better is found (so a coordinate step never
    lowers the objective). Returns ``(x, f(x), evaluations)``.
    """
    a, b = lo, hi
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    n = 2
    while b - a > xtol:
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = f(d)
        n += 1
    x, fx = (c, fc) if fc >= fd else (d, fd)
    if x0 is not None and f0 is not None and f0 >= fx:
        return x0, f0, n
    return x, fx, n


def log_evidence(
    trace: Trace,
    model: NoiseModel,
    *,
    max_steps: int | None = None,
    particles: int = CALIB_PARTICLES,
    seed: int = 0,
    filter_name: str = "fastslam2",
) -> float:
    """The filter's log-evidence estimate ``sum_t diagnostics["log_evidence"]`` of ``trace``'s
    first ``max_steps`` steps under ``model`` (``-inf`` if the filter diverged).

    FastSLAM (``filter_name``) with ``particles`` particles, systematic resampling when the ESS
    falls below half, filter seed ``seed`` (common random numbers across models).
    """
    import filters
    from grr_env.replay.robust import RobustFilter, trace_control_psd

    tr = model.apply(trace)
    flt: Any = filters.make(
        filter_name, resampler="systematic", n_particles=particles, seed=seed,
        resample_threshold=0.5, **tr.filter_params(),
    )  # fmt: skip
    psd = trace_control_psd(tr)  # steps cut at the sighting times: Q = diag(psd) / dt
    if model.range_proportional or psd is not None:
        flt = RobustFilter(
            flt, range_per_metre=model.range_sigma if model.range_proportional else None,
            control_psd=psd,
        )  # fmt: skip
    flt.reset(np.asarray(tr.initial_pose, dtype=np.float64))
    steps = len(tr) if max_steps is None else min(len(tr), int(max_steps))
    total = 0.0
    for t in range(steps):
        try:
            flt.step(tr.controls[t], tr.observations(t), float(tr.dt[t]))
        except filters.FilterDivergedError:
            return -math.inf
        ev = float(flt.belief().diagnostics.get("log_evidence", 0.0))
        if not math.isfinite(ev):
            return -math.inf
        total += ev
    return total


def calibrate_self(
    trace: Trace,
    *,
    max_steps: int = 1500,
    particles: int = CALIB_PARTICLES,
    sweeps: int = 2,
    seed: int = 0,
    xtol: float = 0.1,
    search_range: dict[str, tuple[float, float]] | None = None,
    range_proportional: bool = False,
) -> NoiseModel:
    """Noise from the log alone: maximise :func:`log_evidence` over the four log-sigmas.

    Coordinate ascent (module docstring): sweep 1 runs a golden-section search over each
    parameter's whole bracket (:data:`SEARCH_RANGE`) in the order range, bearing, v, omega;
    later sweeps search ``±1`` (a factor ``e``) around the current value, clipped to the bracket.
    The start point is the geometric centre of the brackets. Returns the model with
    ``details``: the log evidence reached, the evaluations made and the steps used.
    """
    rng_ = dict(SEARCH_RANGE if search_range is None else search_range)
    if range_proportional and search_range is None:
        rng_["range_sigma"] = PROPORTIONAL_RANGE
    order = ("range_sigma", "bearing_sigma", "v_sigma", "omega_sigma")
    x = {k: 0.5 * (math.log(rng_[k][0]) + math.log(rng_[k][1])) for k in PARAMS}
    evals = 0

    def objective(xs: dict[str, float]) -> float:
        nonlocal evals
        evals += 1
        m = NoiseModel.from_sigmas(
            {k: math.exp(v) for k, v in xs.items()}, range_proportional=range_proportional
        )
        return log_evidence(trace, m, max_steps=max_steps, particles=particles, seed=seed)

    best = objective(x)
    history = [best]
    for sweep in range(int(sweeps)):
        for k in order:
            lo, hi = math.log(rng_[k][0]), math.log(rng_[k][1])
            if sweep > 0:
                lo, hi = max(lo, x[k] - 1.0), min(hi, x[k] + 1.0)

            def f(v: float, k: str = k) -> float:
                return objective({**x, k: v})

            x[k], best, _ = golden_max(f, lo, hi, xtol, x0=x[k], f0=best)
        history.append(best)
    sig = {k: math.exp(v) for k, v in x.items()}
    steps = len(trace) if max_steps is None else min(len(trace), int(max_steps))
    details = {
        **sig,
        "log_evidence": best,
        "log_evidence_per_sweep": history,
        "evaluations": evals,
        "steps": steps,
        "particles": particles,
        "sweeps": int(sweeps),
        "at_bracket_edge": [
            k for k in PARAMS
            if min(abs(x[k] - math.log(rng_[k][0])), abs(x[k] - math.log(rng_[k][1]))) < xtol
        ],
    }  # fmt: skip
    return NoiseModel.from_sigmas(
        sig, source="estimated from the log alone (log-evidence maximisation)", details=details,
        range_proportional=range_proportional,
    )  # fmt: skip


def range_noise_profile(log: Log, edges: FloatArray | None = None) -> dict[str, FloatArray]:
    """Range and bearing residuals against ground truth, binned by true range (an oracle).

    Returns ``edges (B + 1,)`` [m], per bin ``n``, robust ``range_sigma`` [m] and
    ``bearing_sigma`` [rad] (1.4826 * MAD about the bin median) and ``range_bias`` [m].
    """
    if log.groundtruth is None or log.landmarks is None:
        raise ValueError("the range profile needs ground truth of the robot and the landmarks")
    e = np.arange(0.0, 10.5, 1.0) if edges is None else np.asarray(edges, dtype=np.float64)
    gt = log.groundtruth.rows
    sig = log.sightings.rows
    ids = sig[:, 1].astype(np.intp)
    ok = (sig[:, 0] >= gt[0, 0]) & (sig[:, 0] <= gt[-1, 0])
    ok[ok] &= np.isfinite(log.landmarks[ids[ok], 0])
    m, lm = sig[ok], log.landmarks[ids[ok]]
    p = interpolate_poses(gt, m[:, 0])
    rng = np.hypot(lm[:, 0] - p[:, 0], lm[:, 1] - p[:, 1])
    brg = wrap_angle(np.arctan2(lm[:, 1] - p[:, 1], lm[:, 0] - p[:, 0]) - p[:, 2])
    dr, db = m[:, 2] - rng, wrap_angle(m[:, 3] - brg)
    b = np.digitize(rng, e) - 1
    nb = e.shape[0] - 1
    out = {k: np.full(nb, np.nan) for k in ("n", "range_sigma", "bearing_sigma", "range_bias")}
    for i in range(nb):
        sel = b == i
        out["n"][i] = float(np.count_nonzero(sel))
        if np.count_nonzero(sel) >= 20:
            out["range_bias"][i], out["range_sigma"][i], _ = _robust(dr[sel])
            out["bearing_sigma"][i] = _robust(db[sel])[1]
    out["edges"] = e
    return out
