"""A greedy frontier explorer for ``GRRSlam-v0`` that acts on the belief only.

:class:`GreedyExplorer` is the classic frontier strategy (Yamauchi, "A frontier-based approach
for autonomous exploration", CIRA 1997) adapted to a landmark map:

* **What it knows.** The floor plan (walls and bounds: a building plan is prior knowledge, like
  the autopilot's route) and, at every step, the observation dict — the filter's pose estimate
  and its landmark map. It never reads the ground truth, and it does not know where the unseen
  landmarks are (the belief cannot: their slots are zeros).
* **Coverage.** A grid of ``cell`` [m] cells over the world's bounds. A cell is *covered* once
  its centre has been inside the sensor footprint seen from the *estimated* pose: within
  ``coverage_range`` (default 0.75 x the sensor's maximum range), inside the field of view, and
  in line of sight (walls occlude). Landmarks lie in the walls' margins, so a covered corridor
  is one whose landmarks would have been seen.
* **Frontier target.** Free cells (centre at least ``clearance`` from every wall) form an
  8-connected graph whose edge costs grow near walls (``length * (1 + wall_weight /
  clearance)``), so paths follow corridor centres. The target is the reachable uncovered free
  cell of least path cost, where paths that start by turning around pay ``uturn_penalty`` [m]
  (a car-like robot without reverse cannot turn round in a 2.5 m corridor: by default such
  paths are taken only when nothing is reachable ahead). The target is kept until it is
  covered, so the robot does not dither between branches.
* **Revisiting.** When no frontier is left, the target is the mapped landmark whose estimate is
  the most uncertain (largest ``std_forward * std_left``, the square root of its covariance's
  determinant — a D-optimal choice), reached by the same routes (no turning round); the
  explorer heads there until within ``revisit_radius`` and then picks the next.
* **Steering.** Pure pursuit (Coulter 1992) toward the path point ``lookahead`` [m] ahead, from
  the estimated pose: curvature ``k = 2 sin(alpha) / lookahead``; bicycle steering
  ``atan(wheelbase * k)``, unicycle turn rate ``speed * k``; the speed is the cruise speed
  (the env's ``sim.speed`` times ``cruise``, default 1) times ``cos(alpha)`` (at least a
  quarter of it), so sharp turns are slow.

* **Relocalising** (optional, ``relocalise=(on, off)``; off by default). The explorer cannot
  tell from the belief that its estimate is lost (the filter's covariance is over-confident on
  drift). Given a lost signal per step, ``predict(..., wall_mismatch=...)`` — the mean
  difference [m] between a proximity ring's ranges to the real walls and the ranges to the
  known walls from the estimated pose (:func:`grr_env.observation.wall_mismatch`) — it starts a
  *lost spell* when the signal exceeds ``on`` and ends it when the signal falls below ``off``.
  At the start of a spell it heads for the mapped landmark with the cheapest route among those
  first mapped before the signal was last below ``off`` (mapped while the estimate held;
  beyond ``2 * revisit_radius``), to re-observe it, and then explores on. One such target per
  spell. Measured on diagnostic seeds (``docs/results/exploration/lost_signal.md``): alone it
  does not change the explorer's pose error (0.351 against 0.346 m); with the wall reflex,
  which survives lost spells, it cuts the pose error from 0.497 to 0.397 m.

It inherits the filter's errors, like the autopilot: a diverged estimate can steer it into a
wall. It has stable-baselines3's ``predict(obs, state=None, episode_start=None,
deterministic=True)`` signature, batched like :mod:`agents.policies` (per-env memory cleared
where ``episode_start`` is true, or for all envs by :meth:`GreedyExplorer.reset`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agents.policies import observed_poses
from filters.motion import wrap_angle
from grr_env.env import DriveSpec
from grr_env.geometry import min_wall_distance, segments_intersect
from grr_env.world import World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Actions = NDArray[np.float32]

#: Neighbour offsets of the 8-connected grid.
_OFFSETS: tuple[tuple[int, int], ...] = (
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
)


class FrontierGrid:
    """The explorer's static grid over a world: cell centres, free cells and the path graph.

    Args:
        world: the world (only ``bounds`` and ``walls`` are used).
        cell: cell size [m].
        clearance: a cell is free when its centre is at least this far from every wall [m].
        wall_weight: edge cost factor ``1 + wall_weight / clearance`` (clearance averaged over
            the edge's two cells) [m].
    """

    def __init__(
        self, world: World, cell: float = 0.5, clearance: float = 0.6, wall_weight: float = 0.5
    ) -> None:
        for name, v in (("cell", cell), ("clearance", clearance)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        if not (math.isfinite(wall_weight) and wall_weight >= 0):
            raise ValueError(f"wall_weight: expected a finite number >= 0, got {wall_weight!r}")
        xmin, xmax, ymin, ymax = world.bounds
        self.cell = float(cell)
        self.origin = np.array([xmin, ymin], dtype=np.float64)
        self.nx = max(1, math.ceil((xmax - xmin) / cell))
        self.ny = max(1, math.ceil((ymax - ymin) / cell))
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing="ij")
        #: ``(nx * ny, 2)`` cell centres [m]; cell ``k`` is ``(k // ny, k % ny)``.
        self.centres = self.origin + (np.stack([ix.ravel(), iy.ravel()], axis=1) + 0.5) * cell
        self.walls = np.asarray(world.walls, dtype=np.float64).reshape(-1, 4)
        self.wall_clearance = (
            min_wall_distance(self.centres, self.walls)
            if self.walls.shape[0]
            else np.full(self.centres.shape[0], np.inf)
        )
        #: ``(nx * ny,)`` free cells (far enough from every wall).
        self.free = self.wall_clearance >= clearance
        self.graph = self._build_graph(wall_weight)

    @property
    def n_cells(self) -> int:
        """Number of cells ``nx * ny``."""
        return self.nx * self.ny

    def _build_graph(self, wall_weight: float) -> csr_matrix:
        nx, ny = self.nx, self.ny
        free2 = self.free.reshape(nx, ny)
        clear2 = np.minimum(self.wall_clearance, 1e3).reshape(nx, ny)
        rows: list[IntArray] = []
        cols: list[IntArray] = []
        vals: list[FloatArray] = []
        idx = np.arange(nx * ny).reshape(nx, ny)
        for dx, dy in _OFFSETS:  # 8 array expressions over all cells
            xs = slice(max(0, -dx), nx - max(0, dx))
            ys = slice(max(0, -dy), ny - max(0, dy))
            xt = slice(max(0, dx), nx + min(0, dx))
            yt = slice(max(0, dy), ny + min(0, dy))
            ok = free2[xs, ys] & free2[xt, yt]
            c = 0.5 * (clear2[xs, ys] + clear2[xt, yt])
            length = self.cell * math.hypot(dx, dy)
            rows.append(idx[xs, ys][ok])
            cols.append(idx[xt, yt][ok])
            vals.append(length * (1.0 + wall_weight / c[ok]))
        r = np.concatenate(rows)
        return csr_matrix((np.concatenate(vals), (r, np.concatenate(cols))), shape=(nx * ny,) * 2)

    def cell_of(self, xy: FloatArray) -> int:
        """Index of the cell containing ``xy (2,)`` (clamped into the grid)."""
        i = int(np.clip(math.floor((xy[0] - self.origin[0]) / self.cell), 0, self.nx - 1))
        j = int(np.clip(math.floor((xy[1] - self.origin[1]) / self.cell), 0, self.ny - 1))
        return i * self.ny + j

    def nearest_free(self, xy: FloatArray, radius: float = 1.5) -> int | None:
        """The free cell nearest ``xy`` within ``radius`` [m], ``None`` if there is none."""
        k = self.cell_of(xy)
        if self.free[k]:
            return k
        r = max(1, math.ceil(radius / self.cell))
        i0, j0 = divmod(k, self.ny)
        ii = np.arange(max(0, i0 - r), min(self.nx, i0 + r + 1))
        jj = np.arange(max(0, j0 - r), min(self.ny, j0 + r + 1))
        cand = (ii[:, None] * self.ny + jj[None, :]).ravel()
        cand = cand[self.free[cand]]
        if cand.size == 0:
            return None
        d = np.hypot(*(self.centres[cand] - xy).T)
        if d.min() > radius:
            return None
        return int(cand[np.argmin(d)])

    def cells_within(self, xy: FloatArray, radius: float) -> IntArray:
        """Indices of the cells whose centres lie within ``radius`` [m] of ``xy``."""
        r = math.ceil(radius / self.cell) + 1
        i0, j0 = divmod(self.cell_of(xy), self.ny)
        ii = np.arange(max(0, i0 - r), min(self.nx, i0 + r + 1))
        jj = np.arange(max(0, j0 - r), min(self.ny, j0 + r + 1))
        cand = (ii[:, None] * self.ny + jj[None, :]).ravel()
        d2 = np.sum((self.centres[cand] - xy) ** 2, axis=1)
        return np.asarray(cand[d2 <= radius * radius], dtype=np.intp)


def _landmarks_in_world(pose: FloatArray, obs: dict[str, FloatArray]) -> FloatArray:
    """``(F, 2)`` the belief observation's landmarks (estimated robot frame) in the world frame
    of the estimated ``pose`` ``(3,)``."""
    rel = np.asarray(obs["landmarks"], dtype=np.float64).reshape(-1, 2)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.asarray(
        pose[:2] + np.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], axis=1)
    )


@dataclass
class _EnvState:
    """Per-env memory of the explorer (coverage and the current target)."""

    covered: NDArray[np.bool_]
    target: int | None = None
    revisit: bool = False
    path: FloatArray | None = None
    progress: int = 0
    #: steps acted so far; per landmark slot the step it was first mapped (-1: not yet)
    step: int = 0
    first_seen: NDArray[np.int64] | None = None
    #: the last step the lost signal was below ``off``; whether a lost spell is on
    last_good: int = 0
    lost: bool = False
    #: lost spells in which a relocalisation target was planned
    relocalisations: int = 0


@dataclass
class _Routes:
    """Route costs [m] from the robot's cell to every cell: directly (``pred_here``, turning
    around allowed, plus the penalty) or from the cell ahead (``pred_ahead``, no turning back
    through the robot) where that is cheaper (``via_ahead``)."""

    here: int
    cost: FloatArray
    pred_here: IntArray
    ahead: int | None = None
    pred_ahead: IntArray | None = None
    via_ahead: NDArray[np.bool_] | None = None


class GreedyExplorer:
    """Frontier explorer on the known floor plan, from the belief (see the module docstring).

    Args:
        world: the env's world (walls and bounds), or one per sub-env of a vector env.
        spec: the env's :class:`~grr_env.env.DriveSpec` (action scaling, vehicle and sensor
            parameters), or one per sub-env.
        cell: grid cell size [m].
        clearance: minimum wall distance of a free cell [m]; default ``robot_radius + 0.35``.
        coverage_range: sensor footprint radius for coverage [m]; default ``0.75 * max_range``.
        wall_weight: path cost weight near walls [m] (see :class:`FrontierGrid`).
        uturn_penalty: extra path cost [m] of routes that start by turning around; the
            default (1 km) forbids it wherever a route ahead exists (a 2.5 m corridor is
            no wider than the car's 2 m turning circle plus its 0.5 m body).
        lookahead: pure-pursuit lookahead distance [m].
        revisit_radius: a revisited landmark counts as reached within this distance [m].
        max_deviation: replan when the estimated pose is this far from the planned path [m].
        relocalise: ``(on, off)`` thresholds [m] of the lost signal (module docstring,
            Relocalising), ``on > off >= 0``; ``None`` (default): no relocalisation, and
            ``wall_mismatch`` is ignored.
        cruise: the cruise speed as a fraction of the env's (``sim.speed``), in ``(0, 1]``;
            the default 1 drives at the env's cruise speed. The planned paths and the
            pure-pursuit curvature do not depend on it; a slower explorer takes more steps,
            sensor readings and filter updates per metre (module docstring, Steering).

    Build it with :meth:`from_env` from an env, a Gymnasium vector env or an SB3 ``VecEnv``.
    With ``world="random"`` the world changes at every reset: rebuild the explorer then.
    """

    def __init__(
        self,
        world: World | Sequence[World],
        spec: DriveSpec | Sequence[DriveSpec],
        *,
        cell: float = 0.5,
        clearance: float | None = None,
        coverage_range: float | None = None,
        wall_weight: float = 0.5,
        uturn_penalty: float = 1000.0,
        lookahead: float = 1.0,
        revisit_radius: float = 1.5,
        max_deviation: float = 1.5,
        relocalise: tuple[float, float] | None = None,
        cruise: float = 1.0,
    ) -> None:
        worlds = [world] if isinstance(world, World) else list(world)
        specs = [spec] if isinstance(spec, DriveSpec) else list(spec)
        if not worlds or not all(isinstance(w, World) for w in worlds):
            raise TypeError("world: expected a World or a non-empty sequence of them")
        if not specs or not all(isinstance(s, DriveSpec) for s in specs):
            raise TypeError("spec: expected a DriveSpec or a non-empty sequence of them")
        if len(worlds) != len(specs) and 1 not in (len(worlds), len(specs)):
            raise ValueError(f"got {len(worlds)} worlds but {len(specs)} drive specs")
        for name, v in (
            ("uturn_penalty", uturn_penalty),
            ("lookahead", lookahead),
            ("revisit_radius", revisit_radius),
            ("max_deviation", max_deviation),
        ):
            positive = name in ("lookahead", "max_deviation")
            if not (math.isfinite(v) and (v > 0 if positive else v >= 0)):
                bound = "> 0" if positive else ">= 0"
                raise ValueError(f"{name}: expected a finite number {bound}, got {v!r}")
        if relocalise is not None:
            try:
                on, off = (float(v) for v in relocalise)
            except (TypeError, ValueError):
                raise ValueError(
                    f"relocalise: expected (on, off) thresholds in m, got {relocalise!r}"
                ) from None
            if not (math.isfinite(on) and math.isfinite(off) and on > off >= 0):
                raise ValueError(f"relocalise: expected finite on > off >= 0, got {relocalise!r}")
            relocalise = (on, off)
        if isinstance(cruise, bool) or not isinstance(cruise, int | float) or not (
            math.isfinite(cruise) and 0.0 < cruise <= 1.0
        ):
            raise ValueError(f"cruise: expected a fraction in (0, 1], got {cruise!r}")
        self.relocalise = relocalise
        self.cruise = float(cruise)
        n = max(len(worlds), len(specs))
        self.worlds = worlds * n if len(worlds) == 1 else worlds
        self.specs = specs * n if len(specs) == 1 else specs
        self.cell = float(cell)
        self.wall_weight = float(wall_weight)
        self.uturn_penalty = float(uturn_penalty)
        self.lookahead = float(lookahead)
        self.revisit_radius = float(revisit_radius)
        self.max_deviation = float(max_deviation)
        self._clearance = clearance
        self._coverage_range = coverage_range
        # one grid per distinct world object (a vector env of one world shares it)
        self._grids: dict[int, FrontierGrid] = {}
        for w, s in zip(self.worlds, self.specs, strict=True):
            if id(w) not in self._grids:
                c = s.sim.robot_radius + 0.35 if clearance is None else float(clearance)
                self._grids[id(w)] = FrontierGrid(w, self.cell, c, self.wall_weight)
        self._states: list[_EnvState] = []

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> GreedyExplorer:
        """The explorer for ``env``: a (wrapped) ``GRRSlamEnv``, a Gymnasium ``VectorEnv`` or an
        SB3 ``VecEnv``; ``kwargs`` go to the constructor."""
        if hasattr(env, "env_method"):  # stable-baselines3 VecEnv
            return cls(list(env.get_attr("world")), list(env.env_method("drive_spec")), **kwargs)
        if hasattr(env, "call") and hasattr(env, "num_envs"):  # gymnasium VectorEnv
            return cls(list(env.get_attr("world")), list(env.call("drive_spec")), **kwargs)
        unwrapped = getattr(env, "unwrapped", env)
        fn = getattr(unwrapped, "drive_spec", None)
        if fn is None or not isinstance(getattr(unwrapped, "world", None), World):
            raise TypeError(f"{type(env).__name__} is not a GRRSlam-v0 env (no drive_spec/world)")
        return cls(unwrapped.world, fn(), **kwargs)

    # ------------------------------------------------------------------ memory
    def reset(self) -> None:
        """Forget every env's coverage and target (call after ``env.reset()`` in a plain loop,
        or pass ``episode_start``)."""
        self._states = []

    def _grid(self, i: int) -> FrontierGrid:
        return self._grids[id(self.worlds[i])]

    def _new_state(self, i: int) -> _EnvState:
        return _EnvState(covered=np.zeros(self._grid(i).n_cells, dtype=bool))

    def _ensure(self, n: int) -> None:
        if len(self.specs) > 1 and len(self.specs) != n:
            raise ValueError(
                f"observation batch of {n} envs, but the explorer has {len(self.specs)}"
            )
        if len(self._states) != n:
            self._states = [self._new_state(i if len(self.specs) > 1 else 0) for i in range(n)]

    # ------------------------------------------------------------------ coverage
    def _update_coverage(self, i: int, st: _EnvState, pose: FloatArray) -> None:
        grid = self._grid(i)
        sim = self.specs[i].sim
        rng = 0.75 * sim.max_range if self._coverage_range is None else self._coverage_range
        xy = pose[:2]
        near = grid.cells_within(xy, max(1.0, self.cell))
        st.covered[near] = True  # the robot's own surroundings, whatever the field of view
        cand = grid.cells_within(xy, rng)
        cand = cand[~st.covered[cand]]
        if cand.size == 0:
            return
        d = grid.centres[cand] - xy
        if sim.fov < 2 * math.pi:
            bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
            cand = cand[np.abs(bearing) <= 0.5 * sim.fov]
            if cand.size == 0:
                return
        if grid.walls.shape[0]:
            origin = np.broadcast_to(xy, (cand.size, 2))
            blocked = segments_intersect(origin, grid.centres[cand], grid.walls).any(axis=1)
            cand = cand[~blocked]
        st.covered[cand] = True

    # ------------------------------------------------------------------ targets
    def _behind_graph(self, i: int, pose: FloatArray, here: int) -> csr_matrix:
        """The path graph without the robot's cell and the cells just behind it (within
        ``2 * lookahead``, bearing beyond +-90 deg): paths from the cell ahead cannot turn
        back through the robot."""
        grid = self._grid(i)
        near = grid.cells_within(pose[:2], 2.0 * self.lookahead)
        d = grid.centres[near] - pose[:2]
        bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        keep = np.ones(grid.n_cells)
        keep[near[np.abs(bearing) > 0.5 * math.pi]] = 0.0
        keep[here] = 0.0
        g = csr_matrix(grid.graph.multiply(keep[:, None]).multiply(keep[None, :]))
        g.eliminate_zeros()
        return g

    @staticmethod
    def _backtrack(pred: IntArray, source: int, target: int) -> list[int] | None:
        """Cells from ``source`` to ``target`` along dijkstra predecessors (rooted at source)."""
        cells = [target]
        k = target
        while k != source:
            k = int(pred[k])
            if k < 0:
                return None
            cells.append(k)
        return cells[::-1]

    def _route_costs(self, i: int, pose: FloatArray) -> _Routes | None:
        """Path costs from the robot to every cell, turning around paying ``uturn_penalty``."""
        grid = self._grid(i)
        here = grid.nearest_free(pose[:2])
        if here is None:
            return None
        d_here, p_here = dijkstra(grid.graph, indices=here, return_predecessors=True)
        cost = np.asarray(d_here, dtype=np.float64) + self.uturn_penalty
        ahead_xy = pose[:2] + self.lookahead * np.array([math.cos(pose[2]), math.sin(pose[2])])
        ahead = grid.nearest_free(ahead_xy, radius=0.5 * self.lookahead)
        routes = _Routes(here, cost, np.asarray(p_here, dtype=np.intp))
        if ahead is not None and ahead != here:
            d_a, p_a = dijkstra(
                self._behind_graph(i, pose, here), indices=ahead, return_predecessors=True
            )
            d_ahead = np.asarray(d_a, dtype=np.float64) + self.lookahead
            routes.via_ahead = d_ahead < cost
            routes.cost = np.where(routes.via_ahead, d_ahead, cost)
            routes.ahead = ahead
            routes.pred_ahead = np.asarray(p_a, dtype=np.intp)
        return routes

    def _route_to(self, r: _Routes, target: int) -> list[int] | None:
        """The cells of the cheapest route to ``target`` (``None``: unreachable)."""
        if not np.isfinite(r.cost[target]):
            return None
        if r.via_ahead is not None and r.via_ahead[target]:
            assert r.pred_ahead is not None and r.ahead is not None
            tail = self._backtrack(r.pred_ahead, r.ahead, target)
            return None if tail is None else [r.here, *tail]
        return self._backtrack(r.pred_here, r.here, target)

    def _plan_frontier(self, i: int, st: _EnvState, r: _Routes) -> list[int] | None:
        """The route to the cheapest uncovered free cell, ``None`` if none is reachable."""
        cand = self._grid(i).free & ~st.covered & np.isfinite(r.cost)
        if not cand.any():
            return None
        return self._route_to(r, int(np.argmin(np.where(cand, r.cost, np.inf))))

    def _plan_revisit(
        self, i: int, pose: FloatArray, obs: dict[str, FloatArray], r: _Routes
    ) -> list[int] | None:
        """The route to the most uncertain mapped landmark (beyond ``2 * revisit_radius``)."""
        seen = np.asarray(obs["landmark_seen"], dtype=np.float64) > 0.5
        if not seen.any():
            return None
        grid = self._grid(i)
        std = np.asarray(obs["landmark_std"], dtype=np.float64).reshape(-1, 2)
        world_xy = _landmarks_in_world(pose, obs)
        dist = np.hypot(*(world_xy - pose[:2]).T)
        score = np.where(seen & (dist > 2.0 * self.revisit_radius), std[:, 0] * std[:, 1], -np.inf)
        for j in np.argsort(-score):  # most uncertain first, skipping unreachable ones
            if not np.isfinite(score[j]):
                break
            k = grid.nearest_free(world_xy[j], radius=2.0)
            cells = None if k is None else self._route_to(r, k)
            if cells is not None:
                return cells
        return None

    def _replan(self, i: int, st: _EnvState, pose: FloatArray, obs: dict[str, FloatArray]) -> None:
        routes = self._route_costs(i, pose)
        cells = None if routes is None else self._plan_frontier(i, st, routes)
        st.revisit = cells is None
        if cells is None and routes is not None:
            cells = self._plan_revisit(i, pose, obs, routes)
        if cells is None:
            st.target, st.path, st.progress = None, None, 0
            return
        st.target = cells[-1]
        st.path = np.asarray(self._grid(i).centres[cells], dtype=np.float64)
        st.progress = 0

    def _needs_replan(self, i: int, st: _EnvState, pose: FloatArray) -> bool:
        if st.target is None or st.path is None:
            return True
        if st.revisit:
            xy = self._grid(i).centres[st.target]
            if math.hypot(xy[0] - pose[0], xy[1] - pose[1]) <= self.revisit_radius:
                return True
        elif st.covered[st.target]:
            return True
        d = np.hypot(st.path[st.progress :, 0] - pose[0], st.path[st.progress :, 1] - pose[1])
        return bool(d.min() > self.max_deviation)

    # ------------------------------------------------------------------ control
    def _command(self, i: int, st: _EnvState, pose: FloatArray) -> FloatArray:
        sim = self.specs[i].sim
        if st.path is None:  # nothing to do: roll straight ahead slowly
            return np.array([0.25 * self.cruise * sim.speed, 0.0])
        path = st.path
        d = np.hypot(path[st.progress :, 0] - pose[0], path[st.progress :, 1] - pose[1])
        st.progress += int(np.argmin(d))  # progress along the path never goes back
        d = d[int(np.argmin(d)) :]
        beyond = np.flatnonzero(d >= self.lookahead)
        goal = path[st.progress + int(beyond[0])] if beyond.size else path[-1]
        dist = max(self.lookahead, math.hypot(goal[0] - pose[0], goal[1] - pose[1]))
        alpha = float(wrap_angle(math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2]))
        kappa = 2.0 * math.sin(alpha) / dist
        speed = self.cruise * sim.speed * max(0.25, math.cos(alpha))
        behind = abs(alpha) > 0.5 * math.pi  # goal behind: full lock toward it
        if sim.motion == "bicycle":
            turn = (
                math.copysign(sim.max_steer, alpha) if behind else math.atan(sim.wheelbase * kappa)
            )
        else:
            turn = math.copysign(sim.max_turn_rate, alpha) if behind else speed * kappa
        return np.array([speed, turn])

    def _plan_relocalise(
        self, i: int, st: _EnvState, pose: FloatArray, obs: dict[str, FloatArray]
    ) -> bool:
        """Target the cheapest-route landmark first mapped before ``st.last_good``."""
        assert st.first_seen is not None
        old = np.flatnonzero((st.first_seen >= 0) & (st.first_seen < st.last_good))
        if old.size == 0:
            return False
        r = self._route_costs(i, pose)
        if r is None:
            return False
        grid = self._grid(i)
        xy = _landmarks_in_world(pose, obs)[old]
        best, best_cost = None, math.inf
        for p in xy:
            if math.hypot(p[0] - pose[0], p[1] - pose[1]) < 2.0 * self.revisit_radius:
                continue
            k = grid.nearest_free(p, radius=2.0)
            if k is not None and r.cost[k] < best_cost:
                best, best_cost = k, float(r.cost[k])
        cells = None if best is None else self._route_to(r, best)
        if cells is None:
            return False
        st.target, st.revisit, st.progress = cells[-1], True, 0
        st.path = np.asarray(grid.centres[cells], dtype=np.float64)
        return True

    def _track_lost(
        self, i: int, st: _EnvState, pose: FloatArray, obs: dict[str, FloatArray], mismatch: float
    ) -> None:
        """Update the landmarks' first-mapped steps and the lost spell; plan on its start."""
        assert self.relocalise is not None
        seen = np.asarray(obs["landmark_seen"], dtype=np.float64).reshape(-1) > 0.5
        if st.first_seen is None or st.first_seen.shape != seen.shape:
            st.first_seen = np.full(seen.shape, -1, dtype=np.int64)
        st.first_seen[seen & (st.first_seen < 0)] = st.step
        on, off = self.relocalise
        if mismatch < off:
            st.last_good, st.lost = st.step, False
        elif mismatch > on and not st.lost:
            st.lost = True
            st.relocalisations += int(self._plan_relocalise(i, st, pose, obs))

    def _act(
        self,
        i: int,
        st: _EnvState,
        pose: FloatArray,
        obs: dict[str, FloatArray],
        mismatch: float | None = None,
    ) -> Actions:
        if self.relocalise is not None and mismatch is not None:
            self._track_lost(i, st, pose, obs, mismatch)
        st.step += 1
        self._update_coverage(i, st, pose)
        if self._needs_replan(i, st, pose):
            self._replan(i, st, pose, obs)
        return self.specs[i].command_to_action(self._command(i, st, pose))

    def predict(
        self,
        observation: dict[str, NDArray[Any]],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
        wall_mismatch: Any = None,
    ) -> tuple[Actions, None]:
        """``(actions, None)``: ``(2,)`` for one observation, ``(n, 2)`` for a batch of ``n``.

        Args:
            observation: a ``GRRSlam-v0`` observation dict (keys ``pose``, ``landmarks``,
                ``landmark_std``, ``landmark_seen`` are used), or a batch of them.
            state: ignored (not recurrent).
            episode_start: ``(n,)`` flags; env ``i``'s coverage and target restart where true.
            deterministic: ignored (the explorer is deterministic).
            wall_mismatch: ``(n,)`` lost signals [m] (module docstring, Relocalising), used
                only when the explorer was built with ``relocalise``; ``None``: no signal.
        """
        keys = ("pose", "landmarks", "landmark_std", "landmark_seen")
        if not isinstance(observation, dict) or any(k not in observation for k in keys):
            raise ValueError(
                f"observation: expected a GRRSlam-v0 observation dict with keys {', '.join(keys)}"
            )
        poses, single = observed_poses(observation)
        n = poses.shape[0]
        self._ensure(n)
        starts = None
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1)
            if starts.size == 1 and n != 1:
                starts = np.repeat(starts, n)
            if starts.shape != (n,):
                raise ValueError(
                    f"episode_start: expected {n} flags, got shape {np.shape(episode_start)}"
                )
        mism = None
        if wall_mismatch is not None and self.relocalise is not None:
            mism = np.asarray(wall_mismatch, dtype=np.float64).reshape(-1)
            if mism.shape != (n,) or not np.all(np.isfinite(mism)):
                raise ValueError(
                    f"wall_mismatch: expected {n} finite values [m], got {np.shape(wall_mismatch)}"
                )
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):  # one explorer state per env (envs, not particles)
            spec_i = i if len(self.specs) > 1 else 0
            if starts is not None and starts[i]:
                self._states[i] = self._new_state(spec_i)
            obs_i = {
                k: np.asarray(observation[k])[i] if not single else np.asarray(observation[k])
                for k in keys
            }
            m_i = None if mism is None else float(mism[i])
            actions[i] = self._act(spec_i, self._states[i], poses[i], obs_i, m_i)
        return (actions[0] if single else actions), None


__all__ = ["FrontierGrid", "GreedyExplorer"]
