"""The robot simulation that produces :class:`~grr_env.trace.Trace` s.

Pieces (the env and the comparison harness use the same ones):

* :class:`SimConfig` — vehicle, noise and sensor parameters (defaults below).
* :class:`RobotSim` — the true robot: ``step(command)`` moves it, reports the noisy control the
  filter gets, the sensor's observations and whether it collided.
* :class:`WaypointFollower` — steers from the *true* pose toward the next waypoint with a
  rate-limited steering angle (Tim Bailey's ``compute_steering``).
* :func:`simulate` — a follower driving a world's route once, recorded as a Trace.
* :func:`dead_reckoning` — integration of a trace's controls (a baseline).

Noise convention (Bailey's): the true robot moves exactly with the *applied* control (the command
clipped to the vehicle limits); the filter is given that control plus Gaussian noise with
covariance ``SimConfig.control_cov``, drawn independently every step. From the filter's point of
view this is the same as noisy true motion under a known control. Observations come from
:func:`grr_env.sensor.observe` at the new true pose every ``observe_every`` steps.

Randomness: :func:`simulate` builds one ``numpy.random.Generator`` from ``seed``; per step it draws
the control noise (2 normals), then, on observing steps, the observation noise (2 per visible
landmark). Nothing else is random, so one seed gives one trace, bit for bit.

Default parameters, indoor-scaled from Bailey's FastSLAM simulator
----------------------------------------------------------------------
Bailey's outdoor vehicle: V = 3 m/s, wheelbase 4 m, max steer 30 deg, steer rate 20 deg/s,
dt = 0.025 s, sigmaV = 0.3 m/s, sigmaG = 3 deg, max range 30 m, sigmaR = 0.1 m, sigmaB = 1 deg,
an observation every 8 controls (0.2 s), waypoint switching at 1 m. Ours, for a small car-like
robot with a 2-D lidar in 2.5 m corridors:

============================  ==========  =========================================================
parameter                     default     reasoning
============================  ==========  =========================================================
``speed``, ``max_speed``      1.0 m/s     walking pace, typical of indoor mobile robots
``wheelbase``                 0.5 m       small car-like robot; at full lock the turning radius is
                                          1.0 m (``wheelbase / sin(max_steer)``: the model turns
                                          at ``V sin(G) / wheelbase``), inside a 2.5 m corridor's
                                          half width (1.25 m)
``max_steer``                 30 deg      Bailey's
``max_steer_rate``            50 deg/s    Bailey's steering reaches full lock in 1.1 wheelbases
                                          of travel (1.5 s at 3 m/s over 4 m); the same in
                                          wheelbases here: 0.56 m at 1 m/s = 0.6 s -> 50 deg/s
``dt``                        0.1 s       10 Hz odometry/control loop, usual indoors
``sigma_v``                   0.05 m/s    Bailey's noise *intensity* (variance x dt) kept at the
                                          longer step, sigma x sqrt(0.025 / 0.1): 0.15 m/s at
                                          3 m/s, i.e. 5 % of the speed -> 0.05 m/s at 1 m/s
``sigma_g``                   1.5 deg     the same: 3 deg x sqrt(0.025 / 0.1)
``sigma_omega`` (unicycle)    0.052 rad/s the heading-rate noise sigma_g gives the bicycle at the
                                          default speed (V / wheelbase x sigma_g = 3 deg/s)
``max_turn_rate`` (unicycle)  1.0 rad/s   the bicycle's rate at full lock, V sin(30 deg) / 0.5 m
``max_range``                 6.0 m       reliable point-feature range of a small indoor lidar
                                          (Hokuyo-class scanners reach 5.6-10 m on walls)
``min_range``                 0.2 m       the scanner's blind zone; keeps noisy ranges positive
``fov``                       270 deg     a Hokuyo-class 2-D lidar's scan (UST/UTM: 270 deg)
``sigma_r``                   0.05 m      lidar point features: raw ranges are good to 1-3 cm,
                                          feature extraction roughly doubles it (Bailey: 0.1 m
                                          for a generic 30 m sensor)
``sigma_b``                   0.5 deg     the same for bearings (Bailey: 1 deg)
``observe_every``             1 step      a lidar scan per control, 10 Hz
``at_waypoint``               0.5 m       switching distance, the waypoints' 0.5 m spacing
``robot_radius``              0.25 m      body radius for the collision test
============================  ==========  =========================================================

Presets (:data:`SIM_PRESETS`, ``SimConfig(**SIM_PRESETS[name])``; ``grr-slam compare --sim-preset``)
--------------------------------------------------------------------------------------------------
* ``"sparse"`` — controls at 40 Hz, observations at 5 Hz: ``dt = 0.025 s``,
  ``observe_every = 8``, with the control noise std doubled (``sigma_v = 0.1 m/s``,
  ``sigma_g = 3 deg``, ``sigma_omega = 0.104 rad/s``) so that its intensity per second is the
  default's (the variance per step scales with ``dt``); vehicle and sensor as the defaults. On
  real robots odometry runs far faster than landmark sightings (MRCLAM: 67 Hz odometry); here
  FastSLAM 2.0's per-step proposal refines only the last control's prior (see
  :mod:`filters.fastslam`).
* ``"webmap"`` — Tim Bailey and Juan Nieto's FastSLAM simulator, for the ``webmap`` world (its
  ``example_webmap`` map) and ``configfile.m``: V = 3 m/s, wheelbase 4 m, max steer 30 deg at
  20 deg/s, ``dt = 0.025 s``, sigmaV = 0.3 m/s, sigmaG = 3 deg, range 30 m over the half plane
  ahead (``fov = 180 deg``), sigmaR = 0.1 m, sigmaB = 1 deg, waypoints switched at 1 m. The
  simulator observes when its running sum of ``dt`` reaches ``8 * dt``; in floating point eight
  additions of 0.025 fall short of 0.2 (0.19999999999999998), so it observes every **9th**
  control, and ``observe_every = 9`` here. Its filter settings (not part of the simulation): 100
  particles, resampling (stratified) when ``N_eff < 0.75 N``.

Why these and not Bailey's raw numbers: with Bailey's per-control noise (sigmaV = 10 %, sigmaG =
3 deg) at a 4x longer step, a 180 deg / 5 Hz sensor and 1 deg bearing noise, FastSLAM 2.0 (50
particles, RSR) drifts 1-2 m RMS round the paper world's 114 m outer loop — even 1,000 particles
stay near 0.5-0.8 m — far from the paper's tenths of a metre: the problem would be information-
starved rather than a test of resampling. With the defaults (physical values for a car-like robot
with a Hokuyo-class lidar) it is in the paper's range: over seeds 0-11 of the paper lap, pose RMS
0.19-0.81 m, mean 0.41 m (RSR), with occasional larger failures as the paper describes. The values
were chosen from RSR runs alone; nothing was changed after GRR was first run on them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.random import Generator
from numpy.typing import ArrayLike, NDArray

from filters import motion as motion_models
from filters.motion import MOTION_MODELS, wrap_angle
from grr_env.geometry import min_wall_distance, path_crosses_walls, polyline_length
from grr_env.sensor import hide_identities, observe
from grr_env.trace import Trace
from grr_env.world import World, load_world

FloatArray = NDArray[np.float64]

_EMPTY_OBS = np.empty((0, 3), dtype=np.float64)
_EMPTY_OBS.setflags(write=False)


def _is_number(v: object) -> bool:
    """A Python ``int`` or ``float`` that is not a ``bool`` (``True`` is an ``int`` to
    ``isinstance``, and a setting given as ``True`` is a mistake, not ``1``)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


@dataclass(frozen=True)
class SimConfig:
    """Vehicle, noise and sensor parameters of a simulation (see the module docstring).

    Attributes:
        motion: ``"bicycle"`` (controls ``(V [m/s], G [rad])``) or ``"unicycle"``
            (``(v [m/s], omega [rad/s])``).
        dt: control period [s].
        speed: cruise speed of the waypoint follower [m/s].
        max_speed: applied speeds are clipped to ``[-max_speed, max_speed]`` [m/s].
        wheelbase: bicycle wheelbase [m] (the unicycle follower uses it to turn its virtual
            steering angle into a turn rate).
        max_steer: steering angles are clipped to ``[-max_steer, max_steer]`` [rad].
        max_steer_rate: the steering angle changes by at most this per second [rad/s].
        max_turn_rate: unicycle turn rates are clipped to ``[-max_turn_rate, max_turn_rate]``
            [rad/s].
        sigma_v: speed noise of the reported control [m/s].
        sigma_g: steering noise of the reported control (bicycle) [rad].
        sigma_omega: turn-rate noise of the reported control (unicycle) [rad/s].
        max_range: sensor maximum range [m].
        min_range: sensor minimum range [m].
        fov: sensor field of view, centred ahead [rad], in ``(0, 2 pi]``.
        sigma_r: range noise [m].
        sigma_b: bearing noise [rad].
        observe_every: observations on every ``observe_every``-th step (steps ``k - 1``,
            ``2k - 1``, ...).
        at_waypoint: the follower switches to the next waypoint within this distance [m].
        robot_radius: the robot collides when its centre comes this close to a wall [m].
        control_noise: add control noise to the reported control (off: exact odometry).
        sensor_noise: add observation noise (off: exact observations).
        report_ids: the sensor reports landmark identities (off: observation rows carry id
            ``-1``, in bearing order, and the Trace keeps the true ids in ``true_ids`` — for
            filters with unknown data association; see :func:`grr_env.sensor.hide_identities`).
        p_detect: probability that a visible landmark is detected, in ``(0, 1]``.
        clutter_rate: mean number of false detections per scan (Poisson), uniform over the
            sensor footprint; needs ``report_ids=False`` (a false detection has no id).
        max_steps: safety limit of :func:`simulate`; ``None``: 3 x the route length at
            ``speed`` plus 200 steps.
    """

    motion: str = "bicycle"
    dt: float = 0.1
    speed: float = 1.0
    max_speed: float = 1.0
    wheelbase: float = 0.5
    max_steer: float = math.radians(30.0)
    max_steer_rate: float = math.radians(50.0)
    max_turn_rate: float = 1.0
    sigma_v: float = 0.05
    sigma_g: float = math.radians(1.5)
    sigma_omega: float = 0.052
    max_range: float = 6.0
    min_range: float = 0.2
    fov: float = math.radians(270.0)
    sigma_r: float = 0.05
    sigma_b: float = math.radians(0.5)
    observe_every: int = 1
    at_waypoint: float = 0.5
    robot_radius: float = 0.25
    control_noise: bool = True
    sensor_noise: bool = True
    max_steps: int | None = None
    report_ids: bool = True
    p_detect: float = 1.0
    clutter_rate: float = 0.0

    def __post_init__(self) -> None:
        if self.motion not in MOTION_MODELS:
            raise ValueError(
                f"motion: unknown model {self.motion!r}; valid: {', '.join(MOTION_MODELS)}"
            )
        positive = (
            "dt",
            "speed",
            "max_speed",
            "wheelbase",
            "max_steer",
            "max_steer_rate",
            "max_turn_rate",
            "max_range",
            "at_waypoint",
        )
        for name in positive:
            v = getattr(self, name)
            if not (_is_number(v) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        non_negative = (
            "sigma_v",
            "sigma_g",
            "sigma_omega",
            "sigma_r",
            "sigma_b",
            "min_range",
            "robot_radius",
        )
        for name in non_negative:
            v = getattr(self, name)
            if not (_is_number(v) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        if self.speed > self.max_speed:
            raise ValueError(f"speed: {self.speed} exceeds max_speed {self.max_speed}")
        if self.max_steer >= math.pi / 2:
            raise ValueError(f"max_steer: must be < pi/2 rad, got {self.max_steer}")
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range: {self.min_range} must be < max_range {self.max_range}")
        if not (0 < self.fov <= 2 * math.pi + 1e-12):
            raise ValueError(f"fov: expected a value in (0, 2 pi], got {self.fov!r}")
        if (
            isinstance(self.observe_every, bool)
            or not isinstance(self.observe_every, int)
            or (self.observe_every < 1)
        ):
            raise ValueError(f"observe_every: expected an int >= 1, got {self.observe_every!r}")
        if self.max_steps is not None and (
            isinstance(self.max_steps, bool)
            or not isinstance(self.max_steps, int)
            or self.max_steps < 1
        ):
            raise ValueError(f"max_steps: expected None or an int >= 1, got {self.max_steps!r}")
        for name in ("control_noise", "sensor_noise", "report_ids"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: expected a bool")
        if not (_is_number(self.p_detect) and 0 < self.p_detect <= 1):
            raise ValueError(f"p_detect: expected a probability in (0, 1], got {self.p_detect!r}")
        if not (
            _is_number(self.clutter_rate)
            and math.isfinite(self.clutter_rate)
            and self.clutter_rate >= 0
        ):
            raise ValueError(
                f"clutter_rate: expected a finite number >= 0 (false detections per scan), "
                f"got {self.clutter_rate!r}"
            )
        if self.clutter_rate > 0 and self.report_ids:
            raise ValueError(
                "clutter_rate: false detections have no landmark id; set report_ids=False "
                "(unknown data association) to simulate clutter"
            )

    @property
    def control_cov(self) -> FloatArray:
        """``(2, 2)`` covariance of the reported control's noise (the filter's ``control_cov``)."""
        if self.motion == "bicycle":
            return np.diag([self.sigma_v**2, self.sigma_g**2])
        return np.diag([self.sigma_v**2, self.sigma_omega**2])

    @property
    def obs_cov(self) -> FloatArray:
        """``(2, 2)`` covariance of ``(range, bearing)`` noise [m^2, rad^2] (the filter's
        ``obs_cov``)."""
        return np.diag([self.sigma_r**2, self.sigma_b**2])

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-serialisable dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SimConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError`` listing the valid ones."""
        valid = list(cls.__dataclass_fields__)
        unknown = sorted(set(data) - set(valid))
        if unknown:
            raise ValueError(f"unknown SimConfig field(s) {unknown}; valid: {', '.join(valid)}")
        return cls(**data)


#: Named :class:`SimConfig` overrides (module docstring, "Presets").
SIM_PRESETS: dict[str, dict[str, Any]] = {
    "sparse": {
        "dt": 0.025,
        "observe_every": 8,
        "sigma_v": 0.1,
        "sigma_g": math.radians(3.0),
        "sigma_omega": 0.104,
    },
    "webmap": {
        "dt": 0.025,
        "speed": 3.0,
        "max_speed": 3.0,
        "wheelbase": 4.0,
        "max_steer": math.radians(30.0),
        "max_steer_rate": math.radians(20.0),
        "sigma_v": 0.3,
        "sigma_g": math.radians(3.0),
        "max_range": 30.0,
        "fov": math.pi,
        "sigma_r": 0.1,
        "sigma_b": math.radians(1.0),
        "observe_every": 9,
        "at_waypoint": 1.0,
    },
}


def preset_config(name: str, **overrides: Any) -> SimConfig:
    """``SimConfig`` of the preset ``name`` (:data:`SIM_PRESETS`) with ``overrides`` applied;
    an unknown name raises ``ValueError`` listing the presets."""
    if name not in SIM_PRESETS:
        raise ValueError(f"unknown simulation preset {name!r}; valid: {', '.join(SIM_PRESETS)}")
    return SimConfig(**{**SIM_PRESETS[name], **overrides})


@dataclass(frozen=True)
class SimStep:
    """What one :meth:`RobotSim.step` produced.

    Attributes:
        true_pose: ``(3,)`` true pose after the step.
        noisy_control: ``(2,)`` the control as the filter is told it (applied + noise).
        observations: ``(k, 3)`` rows ``(landmark_id, range [m], bearing [rad])``; ``k = 0`` on
            steps without an observation.
        collided: the step's motion crossed a wall or ended closer than ``robot_radius`` to one.
        applied_control: ``(2,)`` the noise-free control the robot actually executed (the
            command after clipping to the limits).
        true_ids: ``None`` when the observations carry their ids; with
            ``SimConfig.report_ids=False`` the ``(k,)`` true id of each row (``-1``: clutter),
            the rows' own ids being ``-1``.
    """

    true_pose: FloatArray
    noisy_control: FloatArray
    observations: FloatArray
    collided: bool
    applied_control: FloatArray
    true_ids: NDArray[np.intp] | None = None


class RobotSim:
    """The true robot in a world.

    ``step(command)`` clips the command to the vehicle limits — speed to ``+-max_speed``; for the
    bicycle the steering angle to ``+-max_steer`` and its change to ``max_steer_rate * dt`` (a
    steering actuator); for the unicycle the turn rate to ``+-max_turn_rate`` — moves the true pose
    by the motion model, and reports the noisy control and observations. The robot is not stopped
    by walls (no contact physics): a step that crosses a wall or ends within ``robot_radius`` of
    one is flagged ``collided`` and the caller decides (the env terminates the episode).

    Args:
        world: the world.
        config: parameters (default :class:`SimConfig`).
        rng: generator for all noise.
        start_pose: ``(3,)`` initial true pose.
    """

    def __init__(
        self, world: World, config: SimConfig | None, rng: Generator, start_pose: ArrayLike
    ) -> None:
        if not isinstance(rng, Generator):
            raise TypeError(f"rng: expected numpy.random.Generator, got {type(rng).__name__}")
        pose = np.asarray(start_pose, dtype=np.float64)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"start_pose: expected 3 finite numbers, got {start_pose!r}")
        self.world = world
        self.config = config if config is not None else SimConfig()
        self.rng = rng
        self._pose = pose.copy()
        self._pose[2] = float(wrap_angle(pose[2]))
        self._steer = 0.0
        self._t = 0
        self._wall_dist = float(min_wall_distance(self._pose[:2], world.walls)[0])
        self._noise_std = np.sqrt(np.diag(self.config.control_cov))

    @property
    def pose(self) -> FloatArray:
        """``(3,)`` current true pose (a copy)."""
        return self._pose.copy()

    @property
    def steps(self) -> int:
        """Steps taken."""
        return self._t

    @property
    def steer(self) -> float:
        """Current (applied) steering angle [rad] (bicycle; 0 for the unicycle)."""
        return self._steer

    def clip(self, command: ArrayLike) -> FloatArray:
        """The command after the vehicle limits, given the current steering angle."""
        cmd = np.asarray(command, dtype=np.float64)
        if cmd.shape != (2,):
            raise ValueError(f"command: expected shape (2,), got {cmd.shape}")
        if not np.isfinite(cmd).all():
            raise ValueError(f"command: expected finite numbers, got {cmd.tolist()}")
        c = self.config
        v = min(max(float(cmd[0]), -c.max_speed), c.max_speed)
        if c.motion == "bicycle":
            g = min(max(float(cmd[1]), -c.max_steer), c.max_steer)
            dg = c.max_steer_rate * c.dt
            g = min(max(g, self._steer - dg), self._steer + dg)
        else:
            g = min(max(float(cmd[1]), -c.max_turn_rate), c.max_turn_rate)
        return np.array([v, g])

    def step(self, command: ArrayLike) -> SimStep:
        """Apply ``command (2,)`` for one ``dt``; see the class docstring."""
        c = self.config
        applied = self.clip(command)
        old = self._pose
        new = motion_models.step(c.motion, old, applied, c.dt, c.wheelbase)
        walls = self.world.walls
        collided = False
        if walls.shape[0]:
            # ``_wall_dist`` is a lower bound of the old position's distance to the nearest wall;
            # a step of length ``ds`` lowers it by at most ``ds``. Only when the bound could fall
            # below the robot radius is the exact distance (and the crossing test) computed.
            ds = math.hypot(new[0] - old[0], new[1] - old[1])
            bound = self._wall_dist - ds
            if bound < c.robot_radius:
                d_new = float(min_wall_distance(new[:2], walls)[0])
                collided = d_new < c.robot_radius
                if not collided and ds >= self._wall_dist:
                    collided = bool(path_crosses_walls(old[:2], new[:2], walls)[0])
                bound = d_new
            self._wall_dist = bound
        self._pose = new
        if c.motion == "bicycle":
            self._steer = float(applied[1])
        noisy = applied.copy()
        if c.control_noise:
            noisy += self._noise_std * self.rng.standard_normal(2)
        self._t += 1
        if self._t % c.observe_every == 0:
            obs = observe(new, self.world, c, self.rng if c.sensor_noise else None)
        else:
            obs = _EMPTY_OBS
        true_ids = None
        if not c.report_ids:
            obs, true_ids = hide_identities(obs)
        return SimStep(
            true_pose=new.copy(),
            noisy_control=noisy,
            observations=obs,
            collided=collided,
            applied_control=applied,
            true_ids=true_ids,
        )


class WaypointFollower:
    """Steers toward the next waypoint from the true pose (Bailey's ``compute_steering``).

    Each call: if the current waypoint is within ``at_waypoint``, switch to the next (after the
    last one, :attr:`done` becomes true and the command is zero speed). The steering angle is
    changed toward pointing the front wheel at the waypoint,
    ``dG = wrap(atan2(wy - y, wx - x) - theta - G)``, by at most ``max_steer_rate * dt``, then
    clipped to ``+-max_steer``. The command is ``(speed, G)`` for the bicycle and
    ``(speed, speed * sin(G) / wheelbase)`` (the bicycle's turn rate) for the unicycle.

    Args:
        waypoints: ``(K, 2)`` waypoints [m], ``K >= 1``.
        config: parameters (default :class:`SimConfig`).
    """

    def __init__(self, waypoints: ArrayLike, config: SimConfig | None = None) -> None:
        wp = np.asarray(waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] != 2 or wp.shape[0] < 1:
            raise ValueError(f"waypoints: expected shape (K, 2) with K >= 1, got {wp.shape}")
        if not np.isfinite(wp).all():
            raise ValueError("waypoints: NaN or infinite value")
        self.waypoints = wp
        self.config = config if config is not None else SimConfig()
        self.index = 0
        self.steer = 0.0
        self.done = False

    def command(self, true_pose: ArrayLike, dt: float | None = None) -> FloatArray:
        """``(2,)`` command for the next step from the true pose ``(3,)``; ``dt`` [s] defaults
        to ``config.dt``."""
        c = self.config
        step_dt = c.dt if dt is None else float(dt)
        p = np.asarray(true_pose, dtype=np.float64)
        if self.done:
            return np.array([0.0, 0.0 if c.motion == "unicycle" else self.steer])
        wx, wy = self.waypoints[self.index]
        if (wx - p[0]) ** 2 + (wy - p[1]) ** 2 < c.at_waypoint**2:
            self.index += 1
            if self.index >= self.waypoints.shape[0]:
                self.done = True
                return self.command(p, step_dt)
            wx, wy = self.waypoints[self.index]
        dg = float(wrap_angle(math.atan2(wy - p[1], wx - p[0]) - p[2] - self.steer))
        max_dg = c.max_steer_rate * step_dt
        dg = min(max(dg, -max_dg), max_dg)
        self.steer = min(max(self.steer + dg, -c.max_steer), c.max_steer)
        if c.motion == "bicycle":
            return np.array([c.speed, self.steer])
        return np.array([c.speed, c.speed * math.sin(self.steer) / c.wheelbase])


def simulate(
    world: World | str,
    route: str = "lap",
    seed: int = 0,
    config: SimConfig | None = None,
) -> Trace:
    """Drive ``route`` of ``world`` once with the :class:`WaypointFollower`; record a Trace.

    Args:
        world: a :class:`World` or a built-in name / JSON path (:func:`load_world`).
        route: route name.
        seed: seed of the one generator feeding all noise (``numpy.random.default_rng(seed)``).
        config: parameters (default :class:`SimConfig`).

    Returns:
        A Trace with noisy controls, observations, ``true_poses (T+1, 3)``, the true landmarks,
        ``model`` (``wheelbase``, ``control_cov``, ``obs_cov``, ``dt``, ``max_range``, ``fov``;
        with ``report_ids=False`` also ``report_ids``, ``min_range``, ``p_detect``,
        ``clutter_rate``), ``true_ids`` (``report_ids=False``: each row's true id) and
        ``meta`` (``source``, ``world``, ``route``, ``seed``, ``config``, ``collisions``).

    Raises:
        RuntimeError: the follower did not reach the route's end within ``max_steps``.
    """
    w = world if isinstance(world, World) else load_world(world)
    cfg = config if config is not None else SimConfig()
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
    waypoints = w.route(route)
    start = w.start_pose(route)
    rng = np.random.default_rng(int(seed))
    robot = RobotSim(w, cfg, rng, start)
    follower = WaypointFollower(waypoints, cfg)
    if cfg.max_steps is not None:
        limit = cfg.max_steps
    else:
        length = polyline_length(np.vstack([start[:2], waypoints]))
        limit = int(3 * length / (cfg.speed * cfg.dt)) + 200
    controls: list[FloatArray] = []
    poses: list[FloatArray] = [start.copy()]
    obs_chunks: list[FloatArray] = []
    id_chunks: list[NDArray[np.intp]] = []
    counts: list[int] = []
    collisions = 0
    pose = start
    while True:
        cmd = follower.command(pose, cfg.dt)
        if follower.done:
            break
        if len(controls) >= limit:
            raise RuntimeError(
                f"simulate: the follower did not finish route {route!r} of world {w.name!r} "
                f"within {limit} steps (waypoint {follower.index} of {waypoints.shape[0]})"
            )
        s = robot.step(cmd)
        pose = s.true_pose
        controls.append(s.noisy_control)
        poses.append(pose)
        obs_chunks.append(s.observations)
        if s.true_ids is not None:
            id_chunks.append(s.true_ids)
        counts.append(s.observations.shape[0])
        collisions += int(s.collided)
    n = len(controls)
    offsets = np.zeros(n + 1, dtype=np.intp)
    np.cumsum(counts, out=offsets[1:])
    obs = np.concatenate(obs_chunks, axis=0) if obs_chunks else np.empty((0, 3))
    model: dict[str, Any] = {
        "wheelbase": cfg.wheelbase,
        "control_cov": cfg.control_cov.tolist(),
        "obs_cov": cfg.obs_cov.tolist(),
        "dt": cfg.dt,
        "max_range": cfg.max_range,
        "fov": cfg.fov,
    }
    true_ids = None
    if not cfg.report_ids:
        true_ids = np.concatenate(id_chunks) if id_chunks else np.zeros(0, dtype=np.intp)
        model.update(
            report_ids=False,
            min_range=cfg.min_range,
            p_detect=cfg.p_detect,
            clutter_rate=cfg.clutter_rate,
        )
    return Trace(
        motion_model=cfg.motion,
        initial_pose=start.copy(),
        controls=np.asarray(controls, dtype=np.float64).reshape(n, 2),
        dt=np.full(n, cfg.dt, dtype=np.float64),
        obs=np.asarray(obs, dtype=np.float64).reshape(-1, 3),
        obs_offsets=offsets,
        n_landmarks=w.n_landmarks,
        true_poses=np.asarray(poses, dtype=np.float64),
        landmarks=np.array(w.landmarks, dtype=np.float64),
        model=model,
        meta={
            "source": "simulate",
            "world": w.name,
            "route": route,
            "seed": int(seed),
            "config": cfg.to_dict(),
            "collisions": collisions,
        },
        true_ids=true_ids,
    )


def dead_reckoning(trace: Trace) -> FloatArray:
    """``(T + 1, 3)`` poses from integrating the trace's controls from its initial pose with
    :func:`filters.motion.step` (no observations)."""
    wheelbase = float(trace.model.get("wheelbase", 1.0))
    out = np.empty((len(trace) + 1, 3), dtype=np.float64)
    out[0] = trace.initial_pose
    for t in range(len(trace)):
        out[t + 1] = motion_models.step(
            trace.motion_model, out[t], trace.controls[t], float(trace.dt[t]), wheelbase
        )
    return out
