"""``GRRSlam-v0``: drive a robot through an indoor landmark world while FastSLAM maps it.

See :class:`GRRSlamEnv` for the spaces, rewards and episode rules, :func:`default_config` for every
tunable, and :mod:`grr_env.render` for the frames.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final, SupportsFloat

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

import filters
from filters.belief import Belief
from filters.motion import wrap_angle
from grr_env import libm, metrics
from grr_env import observation as ego
from grr_env.render import HumanWindow, Renderer, Scene
from grr_env.simulate import RobotSim, SimConfig, SimStep
from grr_env.world import World, load_world, random_world

FloatArray = NDArray[np.float64]
ObsDict = dict[str, NDArray[np.float32]]

#: Names of the reward terms, in the order they are summed (see :class:`GRRSlamEnv`).
REWARD_TERMS: Final[tuple[str, ...]] = (
    "discovery",
    "map_information",
    "pose_information",
    "accuracy",
    "collision",
    "step",
)

#: Keys of the observation dict, in order.
OBS_KEYS: Final[tuple[str, ...]] = (
    "pose",
    "pose_std",
    "pose_corr",
    "landmarks",
    "landmark_std",
    "landmark_corr",
    "landmark_seen",
    "ess",
)

#: ``filters.make`` arguments the env sets itself (not allowed in ``config["filter_params"]``).
_RESERVED_FILTER_PARAMS: Final[tuple[str, ...]] = (
    "resampler",
    "n_particles",
    "seed",
    "n_landmarks",
)

#: ``config["observation"]`` choices (see :class:`GRRSlamEnv`, Observation Space).
OBSERVATIONS: Final[tuple[str, ...]] = ("belief", "egocentric")

#: ``options`` accepted by :meth:`GRRSlamEnv.reset`.
RESET_OPTIONS: Final[tuple[str, ...]] = ("start_pose",)


# ---------------------------------------------------------------------- episode rules
# Small named checks shared by every env that follows GRRSlam-v0's episode rules (a vector
# env mirrors them by calling these).


def check_reset_options(options: object) -> FloatArray | None:
    """The start pose ``(3,)`` of ``reset``'s ``options`` (``None`` when not given).

    Raises:
        TypeError: ``options`` is neither ``None`` nor a mapping.
        ValueError: unknown keys; a start pose that is not 3 finite numbers.
    """
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(
            f"reset options: expected a mapping such as {{'start_pose': (x, y, theta)}} or "
            f"None, got {type(options).__name__} {options!r}"
        )
    unknown = sorted(map(str, set(options) - set(RESET_OPTIONS)))
    if unknown:
        raise ValueError(
            f"reset options: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"valid: {', '.join(RESET_OPTIONS)}"
        )
    if options.get("start_pose") is None:
        return None
    try:
        start = np.asarray(options["start_pose"], dtype=np.float64)
    except (TypeError, ValueError):
        start = np.full(0, np.nan)
    if start.shape != (3,) or not np.isfinite(start).all():
        raise ValueError(
            f"reset options['start_pose']: expected 3 finite numbers, "
            f"got {options['start_pose']!r}"
        )
    return start


def check_start_pose(world: World, pose: FloatArray, robot_radius: float) -> None:
    """``ValueError`` unless ``pose``'s position lies inside ``world.bounds`` and farther than
    ``robot_radius`` [m] from every wall (a start there would collide at once).

    Only the wall segments are known, so a point in a region closed off by walls (e.g. inside a
    block between two corridors) but clear of them is accepted.
    """
    x, y = float(pose[0]), float(pose[1])
    xmin, xmax, ymin, ymax = world.bounds
    if not (xmin <= x <= xmax and ymin <= y <= ymax):
        raise ValueError(
            f"reset options['start_pose']: ({x:g}, {y:g}) lies outside world {world.name!r} "
            f"(x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}])"
        )
    if world.walls.shape[0]:
        d = float(world.wall_distance(np.array([[x, y]]))[0])
        if d <= robot_radius:
            raise ValueError(
                f"reset options['start_pose']: ({x:g}, {y:g}) is {d:.3g} m from a wall of "
                f"world {world.name!r}, within the robot radius {robot_radius:g} m (it would "
                "collide at once)"
            )


def as_action_array(action: object, what: str = "action") -> FloatArray:
    """``action`` as a float64 array (no shape check), ``ValueError`` naming ``what`` unless it
    holds real numbers: strings, complex numbers or other non-numeric values are refused rather
    than parsed (``"0.5"``) or silently truncated (``1+2j -> 1``)."""
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ValueError(
            f"{what}: expected an array of real numbers, got {action!r} ({exc})"
        ) from exc
    if raw.dtype.kind == "O":
        try:
            return raw.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{what}: expected real numbers, got {action!r} ({exc})") from exc
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"{what}: expected real numbers, got dtype {raw.dtype} ({action!r})")
    return raw.astype(np.float64)


def _prefixed(exc: Exception, where: str) -> Exception:
    """``exc``'s message prefixed with ``where`` (the config key it came from), as a plain
    ``ValueError`` or ``TypeError``."""
    cls = ValueError if isinstance(exc, ValueError) else TypeError
    return cls(f"{where}: {exc}")


def check_episode_running(ended: str | None) -> None:
    """``RuntimeError`` when the episode has ended (``ended`` says how); ``reset`` first."""
    if ended is not None:
        raise RuntimeError(f"the episode has ended ({ended}); call reset() before step()")


@numba.njit(cache=True, nogil=True)
def _fill_observation(
    buf: FloatArray, starts: NDArray[np.int64], mean: FloatArray, cov: FloatArray,
    lm_means: FloatArray, lm_covs: FloatArray, seen: NDArray[np.bool_], ess_frac: float,
    lo: FloatArray, hi: FloatArray,
) -> None:
    """Write the flat observation of a belief into ``buf`` (see
    :meth:`GRRSlamEnv.belief_observation`); ``starts`` are the offsets of :data:`OBS_KEYS`."""
    s_pose, s_std, s_corr, s_lm, s_lstd, s_lcorr, s_seen, s_ess = (
        starts[0], starts[1], starts[2], starts[3], starts[4], starts[5], starts[6], starts[7]
    )
    std = np.empty(3)
    for i in range(3):
        buf[s_pose + i] = mean[i]
        std[i] = math.sqrt(cov[i, i]) if cov[i, i] > 0.0 else 0.0
        buf[s_std + i] = std[i]
    for n, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        d = std[i] * std[j]
        buf[s_corr + n] = cov[i, j] / d if d > 0.0 else 0.0
    buf[s_ess] = ess_frac
    c, sn = math.cos(mean[2]), math.sin(mean[2])
    cc, ss, cs = c * c, sn * sn, c * sn
    for q in range(seen.shape[0]):
        buf[s_seen + q] = 1.0 if seen[q] else 0.0
        if not seen[q]:
            buf[s_lm + 2 * q] = 0.0
            buf[s_lm + 2 * q + 1] = 0.0
            buf[s_lstd + 2 * q] = 0.0
            buf[s_lstd + 2 * q + 1] = 0.0
            buf[s_lcorr + q] = 0.0
            continue
        dx = lm_means[q, 0] - mean[0]
        dy = lm_means[q, 1] - mean[1]
        buf[s_lm + 2 * q] = dx * c + dy * sn  # forward
        buf[s_lm + 2 * q + 1] = -dx * sn + dy * c  # left
        pa, pb, pd = lm_covs[q, 0, 0], lm_covs[q, 0, 1], lm_covs[q, 1, 1]
        ff = cc * pa + ss * pd + (2.0 * cs) * pb  # var(forward)
        ll = (pa + pd) - ff  # var(left): the trace is rotation invariant
        sf = math.sqrt(ff) if ff > 0.0 else 0.0
        sl = math.sqrt(ll) if ll > 0.0 else 0.0
        buf[s_lstd + 2 * q] = sf
        buf[s_lstd + 2 * q + 1] = sl
        fl = (cc - ss) * pb + cs * (pd - pa)  # cov(forward, left)
        buf[s_lcorr + q] = fl / (sf * sl) if sf * sl > 0.0 else 0.0
    for i in range(buf.shape[0]):
        v = buf[i]
        if math.isnan(v):
            v = 0.0
        buf[i] = min(max(v, lo[i]), hi[i])


def default_config() -> dict[str, Any]:
    """Every tunable of :class:`GRRSlamEnv` with its default (a fresh dict each call).

    ``config`` passed to the env is merged over this (the nested dicts ``sim``, ``reward``,
    ``filter_params`` and ``random_world`` key by key); unknown keys raise ``ValueError``.

    Keys:
        sim: :class:`~grr_env.simulate.SimConfig` fields to override (vehicle, noise, sensor,
            ``dt``; defaults and their reasoning in :mod:`grr_env.simulate`). The filter is
            given the same motion model, wheelbase and noise covariances.
        max_steps: truncation step count; ``None``: ``ceil(1.1 * L / (speed * dt))`` with ``L``
            the route length — one autopilot lap (1,952 steps on the paper world's lap) with
            10% slack.
        reverse: ``False``: ``action[0]`` in [-1, 1] maps to speed ``[0, max_speed]``;
            ``True``: to ``[-max_speed, max_speed]``.
        filter_params: extra keyword arguments of :func:`filters.make` (e.g.
            ``resample_threshold``, ``resampler_params``, ``pose_floor``, or deliberately
            mis-specified ``control_cov`` / ``obs_cov``); not ``resampler``, ``n_particles``,
            ``seed`` or ``n_landmarks``, which the env sets.
        reward: weight of each reward term (see the env's docstring); ``0`` disables a term
            (it is still reported in ``info["reward_terms"]``, as 0).
        accuracy_scale: ``s`` [m] of the accuracy term ``exp(-e / s) |v| / max_speed``.
        logdet_floor: ``eps`` [m] added as ``eps^2 I`` to covariances before taking log-dets,
            so a collapsed particle set (zero spread) gives a finite value.
        pose_margin: the ``pose`` observation may leave the world bounds by this much [m]
            before it is clipped.
        random_world: keyword arguments of :func:`grr_env.world.random_world`, used when the
            env is made with ``world="random"`` (a new world from ``np_random`` at every reset).
        render_height: frame height [px] (the width follows from the world's aspect).
        observation: ``"belief"`` (world-frame belief, one slot per landmark id; what the
            scripted drivers read) or ``"egocentric"`` (robot-frame, bounds independent of the
            world: :mod:`grr_env.observation`; what the learned explorer reads).
        egocentric: :class:`grr_env.observation.EgoParams` fields to override.
    """
    return {
        "sim": {},
        "max_steps": None,
        "reverse": False,
        "filter_params": {},
        "reward": {
            "discovery": 1.0,
            "map_information": 0.1,
            "pose_information": 0.1,
            "accuracy": 0.01,
            "collision": -10.0,
            "step": 0.0,
        },
        "accuracy_scale": 0.5,
        "logdet_floor": 0.01,
        "pose_margin": 5.0,
        "random_world": {},
        "render_height": 480,
        "observation": "belief",
        "egocentric": {},
    }


_NESTED: Final[tuple[str, ...]] = ("sim", "reward", "filter_params", "random_world", "egocentric")


def merge_config(config: dict[str, Any] | None) -> dict[str, Any]:
    """``config`` merged over :func:`default_config`, validated (``ValueError`` naming the key)."""
    cfg = default_config()
    if config is None:
        return cfg
    if not isinstance(config, dict):
        raise TypeError(f"config: expected a dict or None, got {type(config).__name__}")
    unknown = sorted(set(config) - set(cfg))
    if unknown:
        raise ValueError(
            f"config: unknown key(s) {', '.join(map(repr, unknown))}; valid: {', '.join(cfg)}"
        )
    for key, value in config.items():
        if key in _NESTED:
            if not isinstance(value, dict):
                raise TypeError(f"config[{key!r}]: expected a dict, got {type(value).__name__}")
            cfg[key] = {**cfg[key], **copy.deepcopy(value)}
        else:
            cfg[key] = copy.deepcopy(value)
    bad_terms = sorted(set(cfg["reward"]) - set(REWARD_TERMS))
    if bad_terms:
        raise ValueError(
            f"config['reward']: unknown term(s) {', '.join(map(repr, bad_terms))}; "
            f"valid: {', '.join(REWARD_TERMS)}"
        )
    for term, weight in cfg["reward"].items():
        if (
            isinstance(weight, bool)
            or not isinstance(weight, int | float)
            or not math.isfinite(weight)
        ):
            raise ValueError(
                f"config['reward'][{term!r}]: expected a finite number, got {weight!r}"
            )
    reserved = sorted(set(cfg["filter_params"]) & set(_RESERVED_FILTER_PARAMS))
    if reserved:
        raise ValueError(
            f"config['filter_params']: {', '.join(map(repr, reserved))} are set by the env "
            "(pass them as constructor arguments)"
        )
    ms = cfg["max_steps"]
    if ms is not None and (isinstance(ms, bool) or not isinstance(ms, int | np.integer) or ms < 1):
        raise ValueError(f"config['max_steps']: expected None or an int >= 1, got {ms!r}")
    for key in ("accuracy_scale", "logdet_floor"):
        v = cfg[key]
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v > 0)
        ):
            raise ValueError(f"config[{key!r}]: expected a finite number > 0, got {v!r}")
    v = cfg["pose_margin"]
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v >= 0):
        raise ValueError(f"config['pose_margin']: expected a finite number >= 0, got {v!r}")
    if not isinstance(cfg["reverse"], bool):
        raise ValueError(f"config['reverse']: expected a bool, got {cfg['reverse']!r}")
    if cfg["observation"] not in OBSERVATIONS:
        raise ValueError(
            f"config['observation']: unknown {cfg['observation']!r}; "
            f"valid: {', '.join(OBSERVATIONS)}"
        )
    ego.EgoParams.from_dict(cfg["egocentric"])  # ValueError naming the bad field
    h = cfg["render_height"]
    if isinstance(h, bool) or not isinstance(h, int | np.integer) or h < 96:
        raise ValueError(f"config['render_height']: expected an int >= 96, got {h!r}")
    return cfg


@dataclass(frozen=True)
class DriveSpec:
    """How actions map to vehicle commands, and the route: what a scripted driver needs.

    Picklable (it crosses process boundaries for vector envs), so a policy can be built from an
    env that lives in a sub-process (``env.call("drive_spec")``).

    Attributes:
        sim: the simulation parameters (vehicle limits, ``dt``, follower settings).
        waypoints: ``(K, 2)`` the route's waypoints [m].
        start_pose: ``(3,)`` the route's start pose.
        reverse: whether ``action[0] = -1`` means full reverse (else standstill).
    """

    sim: SimConfig
    waypoints: FloatArray
    start_pose: FloatArray
    reverse: bool = False

    @property
    def turn_limit(self) -> float:
        """``|action[1]| = 1`` in command units: ``max_steer`` [rad] (bicycle) or
        ``max_turn_rate`` [rad/s] (unicycle)."""
        return self.sim.max_steer if self.sim.motion == "bicycle" else self.sim.max_turn_rate

    def action_to_command(self, action: ArrayLike) -> FloatArray:
        """``(..., 2)`` actions in ``[-1, 1]`` (clipped) -> ``(..., 2)`` commands
        ``(speed [m/s], steering angle [rad] or turn rate [rad/s])``."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        out = np.empty(a.shape, dtype=np.float64)
        vmax = self.sim.max_speed
        out[..., 0] = a[..., 0] * vmax if self.reverse else 0.5 * (a[..., 0] + 1.0) * vmax
        out[..., 1] = a[..., 1] * self.turn_limit
        return out

    def command_to_action(self, command: ArrayLike) -> NDArray[np.float32]:
        """Inverse of :meth:`action_to_command` (commands beyond the limits clip to +-1)."""
        c = np.asarray(command, dtype=np.float64)
        out = np.empty(c.shape, dtype=np.float64)
        vmax = self.sim.max_speed
        out[..., 0] = c[..., 0] / vmax if self.reverse else 2.0 * c[..., 0] / vmax - 1.0
        out[..., 1] = c[..., 1] / self.turn_limit
        return np.clip(out, -1.0, 1.0).astype(np.float32)


class _Path:
    """A growable ``(T, 2)`` float64 buffer (paths for rendering)."""

    def __init__(self, capacity: int) -> None:
        self._buf = np.empty((max(capacity, 16), 2))
        self._n = 0

    def clear(self) -> None:
        self._n = 0

    def append(self, xy: FloatArray) -> None:
        if self._n == self._buf.shape[0]:
            self._buf = np.concatenate([self._buf, np.empty_like(self._buf)])
        self._buf[self._n] = xy
        self._n += 1

    @property
    def array(self) -> FloatArray:
        return self._buf[: self._n]


def _logdet2(a: FloatArray, b: FloatArray, d: FloatArray, eps2: float) -> FloatArray:
    """``0.5 * log det([[a, b], [b, d]] + eps2 I)``, elementwise over arrays."""
    det = (a + eps2) * (d + eps2) - b * b
    return 0.5 * libm.log(np.maximum(det, eps2 * eps2))


class GRRSlamEnv(gym.Env[dict[str, Any], NDArray[np.float32]]):
    """
    ## Description

    A car-like robot drives through an indoor world of corridors with point landmarks (the
    paper's 25 m x 37 m floor with 50 features by default, `grr_env/worlds/paper.json`) while a
    FastSLAM filter — FastSLAM 1.0 or 2.0 with a pluggable resampler, RSR or the paper's
    geometric relation resampling (GRR) among them — estimates the robot's pose and the map
    from noisy odometry and range-bearing measurements (known data association). The agent
    chooses speed and steering; it sees only the filter's *belief*, never the ground truth.
    The task is active SLAM: discover the landmarks and keep the estimate accurate without
    hitting a wall. Scripted drivers are in `agents.policies` (a waypoint autopilot that drives
    the route from the belief, and a random policy).

    One step: the action is clipped to the box and scaled to a command, the true robot moves
    (`grr_env.simulate.RobotSim`: vehicle limits, a rate-limited steering actuator, control
    noise), the sensor observes (every `observe_every` steps: range, field of view, walls
    occlude), and the filter steps with the noisy control and the observations.

    ## Action Space

    `Box(-1, 1, (2,), float32)`. Values outside the box are **clipped** to it (documented
    behaviour, not an error); NaN/inf, or a shape other than `(2,)`, raise `ValueError`.

    | Num | Action   | -1                              | +1                          |
    |-----|----------|---------------------------------|-----------------------------|
    | 0   | speed    | 0 m/s (`-max_speed` if `reverse`) | `max_speed` (1.0 m/s)     |
    | 1   | steering | `-max_steer` (-30°, right)      | `+max_steer` (+30°, left)   |

    Steering is the target front-wheel angle; the actuator moves toward it by at most
    `max_steer_rate * dt` (5° at the defaults) per step. With `sim={"motion": "unicycle"}`
    action 1 is the turn rate, `+-max_turn_rate` (1 rad/s).

    ## Observation Space

    `config["observation"]` selects one of two observations, both computed from the filter's
    belief (never the ground truth):

    - `"belief"` (default): world coordinates, one slot per landmark id (below). Its bounds
      come from the world's size and landmark count, so a policy trained on one world size is
      refused on another; the scripted drivers (`agents.policies`, `agents.greedy`) read it.
    - `"egocentric"`: the estimated robot frame with fixed bounds, the same space on every
      world (`grr_env.observation`, parameters `config["egocentric"]`): what the learned
      explorer (`agents/pretrained/exploration`) reads.

    | Key (egocentric) | Shape | Content                                              |
    |------------------|-------|------------------------------------------------------|
    | `pose_std`       | (3,)  | pose std along estimated forward, left [m]; heading  |
    | `ess`            | (1,)  | effective sample size / N                            |
    | `landmarks`      | (5k,) | k = 8 nearest mapped landmarks (6)                   |
    | `wall_ranges`    | (16,) | ranges to the known walls from the estimated pose (7)|
    | `frontier`       | (8,)  | two cues to the nearest unexplored free cell (8)     |
    | `coverage`       | (8,)  | unexplored fraction of free cells within 6 m, 8 sectors|
    | `motion`         | (2,)  | applied speed / max speed, steering / its limit      |
    | `proximity`      | (m,)  | only with `n_proximity = m > 0` (off by default): a  |
    |                  |       | proximity ring, ranges to the real walls from the    |
    |                  |       | *true* pose, capped at `proximity_range` (2 m)       |

    (6) forward, left [m] in the robot frame (clipped to +-12 m), their std [m], 1 if the slot
    is used; nearest first. (7) 16 rays from the heading anticlockwise, capped at 10 m.
    (8) cos, sin of the bearing to the point 2 m along the shortest grid path, the path length
    [m] (<= 50), 1 if one is reachable; first any path, then paths that do not start by
    turning round.

    The explored grid (0.5 m cells; a cell is explored once seen, in range, field of view and
    line of sight, from the *estimated* pose) is the env's memory of where it has been; it
    restarts at every reset (`GRRSlamEnv.explored_cells()` returns it).

    The `"belief"` observation is a `Dict` of `float32` `Box`es, computed from the belief
    (`filters.Belief`:
    weighted-mean pose, pose covariance, per-landmark mixture mean and covariance, ESS). `F` is
    the world's landmark count (50), one fixed slot per landmark id. Every value is clipped into
    its box (bounds below; `B = (xmin, xmax, ymin, ymax)` the world bounds, `m = pose_margin`
    = 5 m, `D` the bounds' diagonal, 44.7 m on the paper world).

    | Key             | Shape | Content                                      | Min     | Max     |
    |-----------------|-------|----------------------------------------------|---------|---------|
    | `pose`          | (3,)  | estimated `x`, `y` [m] (world), heading [rad]| see (1) | see (1) |
    | `pose_std`      | (3,)  | std of `x`, `y` [m] and heading [rad]        | 0       | D, D, pi|
    | `pose_corr`     | (3,)  | correlations (x-y, x-theta, y-theta)         | -1      | 1       |
    | `landmarks`     | (2F,) | landmark j in the estimated robot frame (2)  | -(D+m)  | D+m     |
    | `landmark_std`  | (2F,) | std of those along forward, left [m]         | 0       | D       |
    | `landmark_corr` | (F,)  | correlation of the forward/left errors       | -1      | 1       |
    | `landmark_seen` | (F,)  | 1 once landmark j is in the map, else 0      | 0       | 1       |
    | `ess`           | (1,)  | effective sample size / N (before resampling)| 0       | 1       |

    (1) `(xmin - m, ymin - m, -pi)` to `(xmax + m, ymax + m, pi)`.
    (2) `(forward, left)` [m] at indices `[2j, 2j + 1]`.

    Unseen landmarks' slots are zeros (and `landmark_seen` 0). The landmark covariance is the
    particles' mixture covariance rotated into the robot frame (it does not include the pose
    uncertainty, which `pose_std`/`pose_corr` carry). The full pose covariance is recoverable
    as `S C S` with `S = diag(pose_std)` and `C` the correlation matrix. Vectors are flat (no
    `(F, 2)` arrays) as stable-baselines3's `MultiInputPolicy` expects.

    ## Rewards

    The reward is the weighted sum of named terms, each reported per step, unweighted, in
    `info["reward_terms"]` (weights: `config["reward"]`, defaults in parentheses):

    - `discovery` (1.0): landmarks that entered the map this step (the belief's `seen` flags).
    - `map_information` (0.1): information gained about the landmarks mapped before this step,
      `sum_j (H_j[t-1] - H_j[t])` with `H = 0.5 log det(P + eps^2 I)` [nats] of each landmark's
      covariance (`eps = logdet_floor` = 1 cm). D-optimality: the log-det shrinks as the map
      firms up, grows when particles disagree about a landmark. New landmarks enter through
      `discovery` only.
    - `pose_information` (0.1): the same for the 2x2 position covariance of the pose.
      Both information terms telescope over an episode (potential-based shaping, Ng et al.
      1999): their sum is the total log-det decrease.
    - `accuracy` (0.01): `exp(-e / s) * |v| / max_speed` with `e` the position error of the
      estimate [m] against the **ground truth**, `s = accuracy_scale` (0.5 m) and `v` the
      applied speed: a bonus per metre driven accurately. The reward may use the truth (the
      observation never does). A bounded bonus rather than a raw error penalty: a negative
      per-step term together with termination on collision would make crashing early pay; and
      weighted by speed, since a per-step bonus paid PPO to park at the start (v 0: 1,952 steps,
      return 25.6, 5 landmarks, in a 60k-step training).
    - `collision` (-10): 1 on the step the robot hits a wall (the episode then terminates).
    - `step` (0): 1 every step; a time cost is off by default for the same reason.

    Measured at the defaults (seeds 0 and 1): the truth-driven autopilot's lap of the paper
    world returns about 76-80 (`discovery` 50, `map_information` 17, `accuracy` 9-13,
    `pose_information` about 0: it telescopes back to its start); the random policy hits a wall
    within about 150 steps and returns about 2.

    ## Starting State

    The route's start pose (paper world: point A, (10, 10.75) heading east), or
    `options["start_pose"]` given to `reset`; the filter starts from it exactly (every particle
    there: the map frame is anchored at the start) with an empty map.

    ## Episode End

    1. Termination: the robot hits a wall (its centre comes within `robot_radius` = 0.25 m of a
       wall, or a step's motion crosses one).
    2. Truncation: `max_steps` steps (default: about one autopilot lap of the route, 1,952 on
       the paper world).

    Once the episode has ended, `step` raises `RuntimeError` until `reset`. `reset`'s
    `options` must be `None` or a mapping (else `TypeError`); `options["start_pose"]` must lie
    inside the world's bounds and farther than `robot_radius` from every wall (else
    `ValueError`; the env then needs a successful `reset`). The rules are the module functions
    `check_reset_options`, `check_start_pose` and `check_episode_running`. When the filter
    raises inside `step` (it diverged: `filters.FilterDivergedError`; or a plugin resampler
    failed), the robot has already moved: `step` re-raises the error and the episode is over
    (later `step` calls raise `RuntimeError` until `reset`). The native vector env does the
    same for all its sub-envs.

    ## Info

    `true_pose` (3,) [m, m, rad]; `pose_error` [m] (xy distance of the weighted-mean estimate
    to the truth); `heading_error` [rad] (absolute, wrapped); `map_error` [m] (RMS over the
    mapped landmarks of the estimate's distance to the truth, `grr_env.metrics.feature_rms`;
    0.0 while none is mapped, see `n_seen`); `n_seen`; `n_observed` (measurements this step);
    `ess`; `distinct` (distinct ancestors in this step's resampling, `N` when it did not
    resample); `resampled`; `grr_selected` (particles GRR selected for extra copies, 0 for other
    schemes); `eep` (the paper's estimation error potential, eq. 3, `grr_env.metrics.eep`);
    `weights_reset`; `collided`; `command` (2,) the command after scaling; `step`;
    `reward_terms` (dict). No wall-clock times (they would break determinism checks).

    ## Seeding

    `reset(seed=s)` seeds `self.np_random`; the world's randomness (control and sensor noise,
    the random world) comes from it alone. The filter's own generator is seeded with one
    integer drawn from `np_random` at reset, *before* any world noise, so two envs that differ
    only in `filter`/`resampler`, reset with one seed and given the same actions, see identical
    true trajectories and measurements (common random numbers), while the filters' draws stay
    independent of the world's. One seed, one episode, bit for bit.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import grr_env
    >>> env = gym.make("GRRSlam-v0", filter="fastslam2", resampler="grr", n_particles=50,
    ...                world="paper", route="lap", render_mode="rgb_array",
    ...                config={"reward": {"accuracy": 0.02}})
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs)[:4]
    ['ess', 'landmark_corr', 'landmark_seen', 'landmark_std']

    ```

    | Parameter     | Type        | Default       | Description                                 |
    |---------------|-------------|---------------|---------------------------------------------|
    | `filter`      | str         | `"fastslam2"` | `filters.available_filters()` (3)           |
    | `resampler`   | str         | `"grr"`       | `filters.available_resamplers()` (4)        |
    | `n_particles` | int         | 50            | particle count `N`                          |
    | `world`       | str, World  | `"paper"`     | built-in name, JSON path, or `"random"` (5) |
    | `route`       | str         | `"lap"`       | start pose; its length sets `max_steps`     |
    | `render_mode` | str or None | None          | `"rgb_array"` or `"human"`                  |
    | `config`      | dict or None| None          | merged over `default_config()`              |

    (3) `fastslam1`, `fastslam2` and plugins. (4) `rsr`, `grr`, `systematic`, `stratified`,
    `multinomial`, `residual` and plugins. (5) `"random"`: a new
    `grr_env.world.random_world` from `np_random` at every reset (`config["random_world"]`
    are its arguments); `F` is then the largest landmark count it can draw.

    Unknown filter, resampler, world or route names raise `ValueError` listing the valid
    ones; a malformed world file raises `ValueError` naming the field.

    ## Vectorized environment

    `gym.make_vec("GRRSlam-v0", num_envs=4, vectorization_mode="async")` (or `"sync"`) and
    stable-baselines3's `SubprocVecEnv` work; the env is plain numpy and picklable.

    ## Version History

    * v0: Initial version. Later additions keep every default observation, reward and random
      stream unchanged: the `egocentric` observation (`config["observation"]`) and, in it, the
      optional proximity ring (`config["egocentric"]["n_proximity"]`, off by default).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}  # noqa: RUF012
    observation_space: spaces.Dict

    def __init__(
        self,
        filter: str = "fastslam2",
        resampler: str = "grr",
        n_particles: int = 50,
        world: str | World = "paper",
        route: str = "lap",
        render_mode: str | None = None,
        config: dict[str, Any] | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: unknown mode {render_mode!r}; valid: None, "
                f"{', '.join(self.metadata['render_modes'])}"
            )
        self.render_mode = render_mode
        if not isinstance(world, str | os.PathLike | World):
            raise TypeError(
                f"world: expected a world name, a JSON path, 'random' or a World, got "
                f"{type(world).__name__} {world!r}"
            )
        if not isinstance(resampler, str) and not callable(getattr(resampler, "resample", None)):
            raise TypeError(
                f"resampler: expected a scheme name (filters.available_resamplers()) or a "
                f"Resampler, got {type(resampler).__name__} {resampler!r}"
            )
        self.config = merge_config(config)
        cfg = self.config
        try:
            self.sim_config = SimConfig.from_dict({**SimConfig().to_dict(), **cfg["sim"]})
        except (TypeError, ValueError) as exc:
            raise _prefixed(exc, "config['sim']") from exc
        self.filter_name = filter
        self.resampler_name = resampler
        self.n_particles = n_particles
        self.route = route
        self._random_world = isinstance(world, str) and world == "random"
        if self._random_world:
            # one throwaway world validates the parameters; slots and bounds cover them all
            try:
                self.world = random_world(np.random.default_rng(0), **cfg["random_world"])
            except (TypeError, ValueError) as exc:
                raise _prefixed(exc, "config['random_world']") from exc
            rw_cfg = cfg["random_world"]
            size_hi = float(rw_cfg.get("size_range", (15.0, 35.0))[1])
            self.n_landmarks = int(rw_cfg.get("n_landmarks_range", (20, 50))[1])
            self._obs_bounds = (0.0, size_hi, 0.0, size_hi)
        else:
            self.world = load_world(world)
            self.n_landmarks = self.world.n_landmarks
            self._obs_bounds = self.world.bounds
        self.world.route(route)  # ValueError listing the valid routes
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.sim_config.dt))}

        # Builds one filter now: unknown names and bad parameters fail here, listing valid ones.
        self._filter = self._make_filter(0)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._egocentric = cfg["observation"] == "egocentric"
        belief_space = self._make_observation_space()
        self._ego_params = self._make_ego_params()
        self._ego_layout = ego.layout(self._ego_params)
        self._ego_state: dict[str, Any] = {}
        self._motion = np.zeros((1, 2))
        self.observation_space = (
            ego.observation_space(self._ego_params) if self._egocentric else belief_space
        )
        # flat layout of the observation (see belief_observation), bounds as float64 copies of
        # the float32 box bounds so that a clipped value cast to float32 stays inside the box
        self._slices: dict[str, slice] = {}
        lows: list[FloatArray] = []
        highs: list[FloatArray] = []
        start = 0
        for key in OBS_KEYS:
            box = belief_space.spaces[key]
            assert isinstance(box, spaces.Box)
            size = int(np.prod(box.shape))
            self._slices[key] = slice(start, start + size)
            lows.append(box.low.astype(np.float64).reshape(-1))
            highs.append(box.high.astype(np.float64).reshape(-1))
            start += size
        self._obs_size = start
        self._obs_starts = np.array([self._slices[k].start for k in OBS_KEYS], dtype=np.int64)
        self._flat_lo = np.concatenate(lows)
        self._flat_hi = np.concatenate(highs)

        self._weights = {t: float(cfg["reward"][t]) for t in REWARD_TERMS}
        self._eps2 = float(cfg["logdet_floor"]) ** 2
        self.max_steps = (
            self._default_max_steps() if cfg["max_steps"] is None else int(cfg["max_steps"])
        )
        self._drive = self._make_drive_spec()
        self._sim: RobotSim | None = None
        self._belief: Belief | None = None
        self._last: SimStep | None = None
        self._true_pose = np.zeros(3)
        self._true_landmarks = self._padded_landmarks()
        self._t = 0
        self._ended: str | None = None  # how the episode ended (None: running)
        self._true_path = _Path(self.max_steps + 1)
        self._est_path = _Path(self.max_steps + 1)
        self._prev_seen = np.zeros(self.n_landmarks, dtype=bool)
        self._prev_h_lm = np.zeros(self.n_landmarks)
        self._prev_h_pose = 0.0
        self._renderer: Renderer | None = None
        self._window: HumanWindow | None = None

    # ------------------------------------------------------------------ construction helpers
    def _make_filter(self, seed: int) -> filters.FastSLAMBase:
        sim = self.sim_config
        params: dict[str, Any] = {
            "motion": sim.motion,
            "wheelbase": sim.wheelbase,
            "control_cov": sim.control_cov,
            "obs_cov": sim.obs_cov,
            **self.config["filter_params"],
        }
        return filters.make(
            self.filter_name,
            resampler=self.resampler_name,
            n_particles=self.n_particles,
            seed=seed,
            n_landmarks=self.n_landmarks,
            **params,
        )

    def _make_ego_params(self) -> ego.EgoParams:
        p = ego.EgoParams.from_dict(self.config["egocentric"])
        if p.explore_range is None:
            d = p.to_dict()
            d["explore_range"] = 0.75 * self.sim_config.max_range
            p = ego.EgoParams.from_dict(d)
        return p

    def _reset_ego_state(self) -> None:
        """The explored-cells grid and the padded walls of the current world (K = 1)."""
        p = self._ego_params
        xmin, _, ymin, _ = self.world.bounds
        nx, ny = ego.grid_shape(self.world.bounds, p.cell)
        walls = np.asarray(self.world.walls, dtype=np.float64).reshape(1, -1, 4)
        st: dict[str, Any] = {
            "walls": np.ascontiguousarray(walls),
            "n_walls": np.array([walls.shape[1]], dtype=np.int64),
            "origin": np.array([[xmin, ymin]], dtype=np.float64),
            "dims": np.array([[nx, ny]], dtype=np.int64),
            "free": np.zeros((1, nx, ny), dtype=np.bool_),
            "explored": np.zeros((1, nx, ny), dtype=np.bool_),
        }
        ego.free_cells(
            st["free"], st["walls"], st["n_walls"], st["origin"], st["dims"], p.cell, p.clearance
        )
        self._ego_state = st

    def explored_cells(self) -> NDArray[np.bool_]:
        """``(nx, ny)`` the egocentric observation's explored grid (a copy; cells of
        ``config["egocentric"]["cell"]`` from the world's lower-left corner). Empty before the
        first reset or with the belief observation."""
        if not self._ego_state:
            return np.zeros((0, 0), dtype=bool)
        return np.array(self._ego_state["explored"][0])

    def _make_observation_space(self) -> spaces.Dict:
        f = self.n_landmarks
        xmin, xmax, ymin, ymax = self._obs_bounds
        m = float(self.config["pose_margin"])
        diag = float(math.hypot(xmax - xmin, ymax - ymin))
        rel = diag + m
        pi = float(np.float32(np.pi))

        def box(low: ArrayLike, high: ArrayLike, shape: tuple[int, ...]) -> spaces.Box:
            lo = np.broadcast_to(np.asarray(low, dtype=np.float32), shape).copy()
            hi = np.broadcast_to(np.asarray(high, dtype=np.float32), shape).copy()
            return spaces.Box(lo, hi, shape=shape, dtype=np.float32)

        return spaces.Dict(
            {
                "pose": box([xmin - m, ymin - m, -pi], [xmax + m, ymax + m, pi], (3,)),
                "pose_std": box(0.0, [diag, diag, pi], (3,)),
                "pose_corr": box(-1.0, 1.0, (3,)),
                "landmarks": box(-rel, rel, (2 * f,)),
                "landmark_std": box(0.0, diag, (2 * f,)),
                "landmark_corr": box(-1.0, 1.0, (f,)),
                "landmark_seen": box(0.0, 1.0, (f,)),
                "ess": box(0.0, 1.0, (1,)),
            }
        )

    def _default_max_steps(self) -> int:
        sim = self.sim_config
        length = self.world.route_length(self.route)
        return math.ceil(1.1 * length / (sim.speed * sim.dt))

    def _make_drive_spec(self) -> DriveSpec:
        return DriveSpec(
            sim=self.sim_config,
            waypoints=np.array(self.world.route(self.route)),
            start_pose=self.world.start_pose(self.route),
            reverse=bool(self.config["reverse"]),
        )

    def _padded_landmarks(self) -> FloatArray:
        out = np.full((self.n_landmarks, 2), np.nan)
        out[: self.world.n_landmarks] = self.world.landmarks
        return out

    # ------------------------------------------------------------------ public helpers
    def drive_spec(self) -> DriveSpec:
        """The action scaling and the route (for scripted drivers; see :class:`DriveSpec`)."""
        return self._drive

    @property
    def belief(self) -> Belief:
        """The filter's belief after the last reset/step (what the observation is made of)."""
        if self._belief is None:
            raise RuntimeError("call reset() first")
        return self._belief

    @property
    def last_sim_step(self) -> SimStep | None:
        """The simulator's output of the last step (true pose, noisy control, measurements);
        ``None`` right after reset. Ground truth: for tests and analysis, not for agents."""
        return self._last

    @property
    def true_pose(self) -> FloatArray:
        """``(3,)`` the robot's true pose now (a copy). Ground truth: for analysis and the
        truth-driven autopilot, never part of the observation."""
        return np.array(self._true_pose)

    @property
    def filter(self) -> filters.FastSLAMBase:
        """The filter instance of the current episode."""
        return self._filter

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsDict, dict[str, Any]]:
        """Start an episode; see the class docstring (Seeding, Starting State)."""
        start = check_reset_options(options)
        super().reset(seed=seed)
        rng = self.np_random
        filter_seed = int(rng.integers(0, 2**63 - 1))
        if self._random_world:
            self.world = random_world(rng, **self.config["random_world"])
            self._drive = self._make_drive_spec()
            self._true_landmarks = self._padded_landmarks()
            self._renderer = None
        if start is None:
            start = self.world.start_pose(self.route)
        else:
            try:
                check_start_pose(self.world, start, self.sim_config.robot_radius)
            except ValueError:
                self._sim = None  # a failed reset leaves the env needing a reset
                raise
        start = start.copy()
        start[2] = float(wrap_angle(start[2]))
        self._sim = RobotSim(self.world, self.sim_config, rng, start)
        self._filter = self._make_filter(filter_seed)
        self._filter.reset(start)
        self._last = None
        self._true_pose = start.copy()
        self._t = 0
        self._ended = None
        b = self._filter.belief()
        self._belief = b
        self._true_path.clear()
        self._est_path.clear()
        self._true_path.append(start[:2])
        self._est_path.append(b.pose_mean[:2])
        self._prev_seen = b.seen.copy()
        self._prev_h_lm = self._landmark_logdets(b)
        self._prev_h_pose = self._pose_logdet(b)
        self._motion = np.zeros((1, 2))
        if self._egocentric:
            self._reset_ego_state()
        obs = self._observe(b)
        info = self._info(b, start, dict.fromkeys(REWARD_TERMS, 0.0), False, np.zeros(2), 0)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: ArrayLike) -> tuple[ObsDict, SupportsFloat, bool, bool, dict[str, Any]]:
        """Advance one ``dt``; see the class docstring (Action Space, Rewards, Episode End)."""
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        check_episode_running(self._ended)
        a = as_action_array(action)
        if a.shape != (2,):
            raise ValueError(f"action: expected shape (2,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected finite numbers, got {a.tolist()}")
        command = self._drive.action_to_command(a)
        s = self._sim.step(command)
        dt = self.sim_config.dt
        try:
            self._filter.step(s.noisy_control, s.observations, dt)
            b = self._filter.belief()
        except Exception as exc:
            # the robot has moved but the belief has not: this episode cannot go on
            self._ended = (
                f"stopped at step {self._t + 1}: the filter raised {type(exc).__name__} after "
                "the robot moved"
            )
            raise
        self._belief = b
        self._last = s
        self._true_pose = s.true_pose
        self._t += 1
        self._true_path.append(s.true_pose[:2])
        self._est_path.append(b.pose_mean[:2])

        terms = self._reward_terms(b, s)
        reward = float(sum(self._weights[k] * terms[k] for k in REWARD_TERMS))
        terminated = bool(s.collided)
        truncated = (not terminated) and self._t >= self.max_steps
        if terminated or truncated:
            self._ended = (
                f"terminated at step {self._t}: collision"
                if terminated
                else f"truncated at max_steps = {self.max_steps}"
            )
        sim = self.sim_config
        turn = sim.max_steer if sim.motion == "bicycle" else sim.max_turn_rate
        self._motion = np.array(
            [[s.applied_control[0] / sim.max_speed, s.applied_control[1] / turn]]
        )
        obs = self._observe(b)
        info = self._info(b, s.true_pose, terms, s.collided, command, s.observations.shape[0])
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, bool(truncated), info

    # ------------------------------------------------------------------ observation
    def _observe(self, b: Belief) -> ObsDict:
        return self.egocentric_observation(b) if self._egocentric else self.belief_observation(b)

    def egocentric_observation(self, b: Belief) -> ObsDict:
        """The egocentric observation dict of a belief (:mod:`grr_env.observation`, K = 1);
        updates the explored grid from the belief's pose (call once per step). The optional
        proximity ring reads the current true pose (:attr:`true_pose`)."""
        if not self._ego_state:
            self._reset_ego_state()
        st = self._ego_state
        p = self._ego_params
        lay = self._ego_layout
        buf = np.empty((1, lay.size))
        ego.observe(
            buf, st["explored"], st["free"], st["origin"], st["dims"], st["walls"],
            st["n_walls"], b.pose_mean[None], b.pose_cov[None], b.landmark_means[None],
            b.landmark_covs[None], b.seen[None], np.array([b.ess / b.n_particles]),
            self._motion, lay.starts, lay.lo, lay.hi, p.n_landmarks, p.n_rays, p.ray_range,
            p.cell, float(p.explore_range or 0.0), self.sim_config.fov, p.lookahead,
            p.n_sectors, p.coverage_radius, self._true_pose[None], p.n_proximity,
            p.proximity_range,
        )
        out = buf[0].astype(np.float32)
        return {k: out[sl] for k, sl in lay.slices.items()}

    def belief_observation(self, b: Belief) -> ObsDict:
        """The observation dict of a belief (the env's observation function; new arrays).

        Everything is written into one flat float64 buffer, NaN (unseen slots) set to 0,
        clipped to the boxes and cast to float32 once; the dict's arrays are slices of it.
        """
        sl = self._slices
        buf = np.empty(self._obs_size)
        _fill_observation(
            buf, self._obs_starts, b.pose_mean, b.pose_cov, b.landmark_means, b.landmark_covs,
            b.seen, b.ess / b.n_particles, self._flat_lo, self._flat_hi,
        )
        out = buf.astype(np.float32)
        return {k: out[s] for k, s in sl.items()}

    # ------------------------------------------------------------------ reward
    def _landmark_logdets(self, b: Belief) -> FloatArray:
        h = np.zeros(self.n_landmarks)
        seen = b.seen
        if seen.any():
            P = b.landmark_covs[seen]
            h[seen] = _logdet2(P[:, 0, 0], 0.5 * (P[:, 0, 1] + P[:, 1, 0]), P[:, 1, 1], self._eps2)
        return h

    def _pose_logdet(self, b: Belief) -> float:
        P = b.pose_cov
        return float(_logdet2(P[0, 0], 0.5 * (P[0, 1] + P[1, 0]), P[1, 1], self._eps2))

    def _reward_terms(self, b: Belief, s: SimStep) -> dict[str, float]:
        seen = b.seen
        old = self._prev_seen
        h_lm = self._landmark_logdets(b)
        h_pose = self._pose_logdet(b)
        err = math.hypot(b.pose_mean[0] - s.true_pose[0], b.pose_mean[1] - s.true_pose[1])
        terms = {
            "discovery": float(np.count_nonzero(seen & ~old)),
            "map_information": float(np.sum(self._prev_h_lm[old] - h_lm[old])),
            "pose_information": self._prev_h_pose - h_pose,
            # per metre driven: standing still earns nothing (else "park at the start" pays)
            "accuracy": math.exp(-err / float(self.config["accuracy_scale"]))
            * abs(float(s.applied_control[0]))
            / self.sim_config.max_speed,
            "collision": 1.0 if s.collided else 0.0,
            "step": 1.0,
        }
        self._prev_seen = seen.copy()
        self._prev_h_lm = h_lm
        self._prev_h_pose = h_pose
        return terms

    # ------------------------------------------------------------------ info
    def _info(
        self,
        b: Belief,
        true_pose: FloatArray,
        terms: dict[str, float],
        collided: bool,
        command: FloatArray,
        n_observed: int,
    ) -> dict[str, Any]:
        mean = b.pose_mean
        map_error = metrics.feature_rms(b.landmark_means, self._true_landmarks, b.seen)
        grr = b.grr
        return {
            "true_pose": np.array(true_pose, dtype=np.float64),
            "pose_error": math.hypot(mean[0] - true_pose[0], mean[1] - true_pose[1]),
            "heading_error": abs(float(wrap_angle(mean[2] - true_pose[2]))),
            "map_error": map_error if math.isfinite(map_error) else 0.0,
            "n_seen": int(np.count_nonzero(b.seen)),
            "n_observed": int(n_observed),
            "ess": float(b.ess),
            "distinct": int(b.distinct),
            "resampled": bool(b.resampled),
            "grr_selected": 0 if grr is None else grr.n_selected,
            "eep": metrics.eep(
                b.pre_resample_weights, b.pre_resample_poses, true_pose, b.ancestors
            ),
            "weights_reset": bool(b.weights_reset),
            "collided": bool(collided),
            "command": np.array(command, dtype=np.float64),
            "step": self._t,
            "reward_terms": dict(terms),
        }

    # ------------------------------------------------------------------ rendering
    def _scene(self) -> Scene:
        b = self.belief
        s = self._last
        true_pose = self._true_pose
        info_err = math.hypot(b.pose_mean[0] - true_pose[0], b.pose_mean[1] - true_pose[1])
        map_err = metrics.feature_rms(b.landmark_means, self._true_landmarks, b.seen)
        lines = [
            f"step {self._t}/{self.max_steps}   {self.filter_name} + {self.resampler_name}, "
            f"N = {b.n_particles}",
            f"pose error {info_err:.3f} m   map error "
            + (f"{map_err:.3f} m" if math.isfinite(map_err) else "-")
            + f"   mapped {int(np.count_nonzero(b.seen))}/{self.world.n_landmarks}",
            f"ESS {b.ess:.1f}   distinct {b.distinct}"
            + (f"   GRR selected {b.grr.n_selected}" if b.grr is not None else ""),
        ]
        observed = (
            s.observations[:, 0].astype(np.intp) if s is not None else np.zeros(0, dtype=np.intp)
        )
        return Scene(
            true_pose=np.asarray(true_pose, dtype=np.float64),
            est_pose=b.pose_mean,
            true_path=self._true_path.array,
            est_path=self._est_path.array,
            particles=b.particle_poses,
            seen_poses=b.pre_resample_poses,
            seen_weights=b.pre_resample_weights,
            landmark_means=b.landmark_means,
            landmark_covs=b.landmark_covs,
            seen=b.seen,
            true_landmarks=self._true_landmarks,
            observed=observed,
            grr=b.grr,
            lines=tuple(lines),
            collided=bool(s.collided) if s is not None else False,
        )

    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: the frame ``(H, W, 3)`` uint8; ``human``: show it, return ``None``.

        Without a render mode, logs a Gymnasium warning and returns ``None`` (Gymnasium's
        convention).
        """
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Set render_mode="rgb_array" or "human" when making the env.'
            )
            return None
        if self._belief is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = Renderer(
                self.world.bounds, self.world.walls, height=int(self.config["render_height"])
            )
        frame = self._renderer.draw(self._scene())
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(fps=float(self.metadata["render_fps"]))
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Close the human-mode window, if any (idempotent)."""
        if self._window is not None:
            self._window.close()
            self._window = None


__all__ = [
    "OBS_KEYS",
    "RESET_OPTIONS",
    "REWARD_TERMS",
    "DriveSpec",
    "GRRSlamEnv",
    "default_config",
    "merge_config",
]
