"""The egocentric observation of ``GRRSlam-v0``: what a policy can use on any world size.

The ``belief`` observation (:mod:`grr_env.env`) gives world coordinates and one slot per landmark
id, so its bounds and its meaning depend on the world: a policy trained on 35 x 35 m random worlds
is refused on the 25 x 37 m paper world, and a network has to memorise walls from coordinates.
This module builds an observation in the **estimated robot frame** with fixed bounds, from the
filter's belief, the known floor plan (walls: a building plan is prior knowledge, as for the
greedy explorer) and an explored-cells grid kept per env:

==============  ========  ==============================================================  =========
key             shape     content                                                          bounds
==============  ========  ==============================================================  =========
``pose_std``    (3,)      pose std along the estimated forward and left axes [m], heading  0..2 m,
                          std [rad]                                                        0..pi
``ess``         (1,)      effective sample size / N                                        0..1
``landmarks``   (5k,)     the ``k`` nearest mapped landmarks, nearest first: forward,      +-R, 0..2
                          left [m] (robot frame), std forward, std left [m], 1 (slot used)
``wall_ranges`` (n,)      distance to the walls along ``n`` rays from the estimated pose  0..r_max
                          (ray ``i`` at ``2 pi i / n`` anticlockwise from the heading) [m]
``frontier``    (8,)      two frontier cues, 4 numbers each: ``cos``, ``sin`` of the      -1..1,
                          bearing to the path point ``lookahead`` ahead on the shortest    0..d_max
                          grid path to the nearest unexplored free cell, that path's
                          length [m], and 1 if a frontier is reachable; first any route,
                          then routes that do not start by turning round
``coverage``    (s,)      fraction of the free cells within ``coverage_radius`` in each   0..1
                          of ``s`` sectors around the heading that are still unexplored
``motion``      (2,)      applied speed / max speed, applied steering / its limit          -1..1
``proximity``   (m,)      only with ``n_proximity = m > 0``: a short-range proximity ring  0..r_p
                          (a bumper / sonar ring), distance from the robot's centre to the
                          walls along ``m`` rays from the **true** pose (ray ``i`` at
                          ``2 pi i / m`` from the true heading), capped at ``r_p`` [m]
==============  ========  ==============================================================  =========

**Proximity ring.** Every other key is computed from the belief and the floor plan, so it is only
as right as the estimate: a robot whose estimate has drifted by a metre plans past a wall it is
about to hit, and nothing in those keys can tell (the filter's covariance is over-confident on
drift). The optional ring is a second, local sensor, as real robots carry (bumpers, sonar or IR
rings, a 2D lidar's short range): it measures the real walls around the real robot, noise-free
and without any draw from the env's generator (so turning it on changes no random stream). It is
off by default (``n_proximity = 0``: the key is absent and the space is unchanged); the scripted
explorer never reads it.

**Explored grid.** Cells of ``cell`` [m] over the world's bounds. A cell is *free* when its
centre is at least ``clearance`` from every wall; it becomes *explored* once its centre has been
inside the sensor footprint seen from the *estimated* pose (within ``explore_range``, inside the
field of view, in line of sight: nearer than the wall along its bearing, from
:data:`VIS_RAYS` rays), or within 1 m of the estimated pose — the greedy explorer's
coverage rule (:mod:`agents.greedy`). Landmarks sit near walls, so a covered corridor is one whose
landmarks would have been seen. The grid is the policy's memory of where it has been.

**Frontier paths.** Breadth-first search over the 8-connected free cells (unit step cost, so the
length is a Chebyshev path length); the second cue starts from the free cell ``lookahead`` ahead
of the robot with the robot's cell and the cells behind it (within ``2 lookahead``) removed, the
"no U-turn" routes a car in a corridor can drive.

**Batched and compiled.** Every per-env quantity is an explicit array with a leading env axis
``K`` (walls padded to ``W`` with a count per env; grids padded to ``(NX, NY)`` with a shape per
env), so one compiled call serves a single env (``K = 1``) and a native vector env alike:
:func:`free_cells` once per world, :func:`observe` every step (it updates ``explored`` in place,
then writes the flat observation). :class:`EgoParams` holds the scalars; :func:`observation_space`
and :func:`layout` give the Dict space and the flat layout (offsets in :data:`KEYS` order).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Final

import numba
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: Keys of the egocentric observation, in order (the flat layout follows it).
KEYS: Final[tuple[str, ...]] = (
    "pose_std",
    "ess",
    "landmarks",
    "wall_ranges",
    "frontier",
    "coverage",
    "motion",
)

#: The optional proximity ring's key, after :data:`KEYS` when ``EgoParams.n_proximity > 0``.
PROXIMITY_KEY: Final[str] = "proximity"

#: Numbers per landmark slot (forward, left, std forward, std left, used).
LANDMARK_FIELDS: Final[int] = 5

#: Rays (over 360 deg) of the explored grid's line-of-sight test.
VIS_RAYS: Final[int] = 90


@dataclass(frozen=True)
class EgoParams:
    """Parameters of the egocentric observation (``config["egocentric"]`` of the env).

    Attributes:
        n_landmarks: ``k``, mapped landmarks shown (nearest first).
        landmark_range: ``R`` [m], landmark coordinates are clipped to ``+-R``.
        n_rays: wall-range rays.
        ray_range: ``r_max`` [m], range cap of the rays.
        cell: explored-grid cell size [m].
        clearance: minimum wall distance of a free cell [m].
        explore_range: sensor footprint radius for the explored grid [m]; ``None``: 0.75 x the
            sensor's maximum range (filled in by the env).
        lookahead: distance along the frontier path of the point the bearing is taken to [m].
        frontier_range: ``d_max`` [m], cap of the frontier path length.
        n_sectors: ``s``, coverage sectors.
        coverage_radius: radius of the coverage sectors [m].
        n_proximity: ``m``, rays of the proximity ring from the true pose; ``0`` (default): no
            ring (no ``proximity`` key).
        proximity_range: ``r_p`` [m], range cap of the proximity ring.
    """

    n_landmarks: int = 8
    landmark_range: float = 12.0
    n_rays: int = 16
    ray_range: float = 10.0
    cell: float = 0.5
    clearance: float = 0.6
    explore_range: float | None = None
    lookahead: float = 2.0
    frontier_range: float = 50.0
    n_sectors: int = 8
    coverage_radius: float = 6.0
    n_proximity: int = 0
    proximity_range: float = 2.0

    def validate(self) -> None:
        """``ValueError`` naming the bad field."""
        for name in ("n_landmarks", "n_rays", "n_sectors"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"config['egocentric'][{name!r}]: expected an int >= 1, got {v!r}")
        v = self.n_proximity
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(
                f"config['egocentric']['n_proximity']: expected an int >= 0, got {v!r}"
            )
        for f in fields(self):
            if f.name in ("n_landmarks", "n_rays", "n_sectors", "n_proximity"):
                continue
            v = getattr(self, f.name)
            if v is None and f.name == "explore_range":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                math.isfinite(v) and v > 0
            ):
                raise ValueError(
                    f"config['egocentric'][{f.name!r}]: expected a finite number > 0, got {v!r}"
                )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EgoParams:
        """From a dict of fields (unknown keys raise ``ValueError``); validated."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(d) - set(valid))
        if unknown:
            raise ValueError(
                f"config['egocentric']: unknown key(s) {', '.join(map(repr, unknown))}; "
                f"valid: {', '.join(valid)}"
            )
        p = cls(**d)
        p.validate()
        return p

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields."""
        return asdict(self)


def keys(p: EgoParams) -> tuple[str, ...]:
    """The observation's keys in layout order: :data:`KEYS`, then :data:`PROXIMITY_KEY` when the
    ring is on."""
    return (*KEYS, PROXIMITY_KEY) if p.n_proximity > 0 else KEYS


def sizes(p: EgoParams) -> dict[str, int]:
    """Flat size of each key of :func:`keys`."""
    out = {
        "pose_std": 3,
        "ess": 1,
        "landmarks": LANDMARK_FIELDS * p.n_landmarks,
        "wall_ranges": p.n_rays,
        "frontier": 8,
        "coverage": p.n_sectors,
        "motion": 2,
    }
    if p.n_proximity > 0:
        out[PROXIMITY_KEY] = p.n_proximity
    return out


def bounds(p: EgoParams) -> dict[str, tuple[FloatArray, FloatArray]]:
    """``(low, high)`` of each key of :func:`keys` (float64; the space's float32 bounds are their
    casts)."""
    pi = float(np.float32(np.pi))
    lm_lo = np.tile([-p.landmark_range, -p.landmark_range, 0.0, 0.0, 0.0], p.n_landmarks)
    lm_hi = np.tile([p.landmark_range, p.landmark_range, 2.0, 2.0, 1.0], p.n_landmarks)
    fr_lo = np.tile([-1.0, -1.0, 0.0, 0.0], 2)
    fr_hi = np.tile([1.0, 1.0, p.frontier_range, 1.0], 2)
    out = {
        "pose_std": (np.zeros(3), np.array([2.0, 2.0, pi])),
        "ess": (np.zeros(1), np.ones(1)),
        "landmarks": (lm_lo, lm_hi),
        "wall_ranges": (np.zeros(p.n_rays), np.full(p.n_rays, p.ray_range)),
        "frontier": (fr_lo, fr_hi),
        "coverage": (np.zeros(p.n_sectors), np.ones(p.n_sectors)),
        "motion": (-np.ones(2), np.ones(2)),
    }
    if p.n_proximity > 0:
        out[PROXIMITY_KEY] = (np.zeros(p.n_proximity), np.full(p.n_proximity, p.proximity_range))
    return out


def observation_space(p: EgoParams) -> spaces.Dict:
    """The Dict of float32 Boxes of :func:`keys` (independent of the world)."""
    out = {}
    for k, (lo, hi) in bounds(p).items():
        out[k] = spaces.Box(
            lo.astype(np.float32), hi.astype(np.float32), shape=lo.shape, dtype=np.float32
        )
    return spaces.Dict({k: out[k] for k in keys(p)})


@dataclass(frozen=True)
class Layout:
    """The flat layout: ``starts`` (offsets in :func:`keys` order), ``size``, clip bounds
    ``lo``/``hi`` (float64 copies of the float32 box bounds) and per-key ``slices``."""

    starts: IntArray
    size: int
    lo: FloatArray
    hi: FloatArray
    slices: dict[str, slice]


def layout(p: EgoParams) -> Layout:
    """The flat layout of :func:`observation_space` (see :class:`Layout`)."""
    sz = sizes(p)
    b = bounds(p)
    starts = []
    slices = {}
    s = 0
    for k in keys(p):
        starts.append(s)
        slices[k] = slice(s, s + sz[k])
        s += sz[k]
    lo = np.concatenate([b[k][0].astype(np.float32).astype(np.float64) for k in keys(p)])
    hi = np.concatenate([b[k][1].astype(np.float32).astype(np.float64) for k in keys(p)])
    return Layout(np.array(starts, dtype=np.int64), s, lo, hi, slices)


def grid_shape(world_bounds: tuple[float, float, float, float], cell: float) -> tuple[int, int]:
    """``(nx, ny)`` cells covering ``(xmin, xmax, ymin, ymax)``."""
    xmin, xmax, ymin, ymax = world_bounds
    return max(1, math.ceil((xmax - xmin) / cell)), max(1, math.ceil((ymax - ymin) / cell))


# ----------------------------------------------------------------------------- compiled kernels


@numba.njit(cache=True, nogil=True)
def _seg_dist2(px: float, py: float, w: FloatArray) -> float:
    ax, ay, bx, by = w[0], w[1], w[2], w[3]
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * ex + (py - ay) * ey) / ll
        t = min(max(t, 0.0), 1.0)
    dx, dy = ax + t * ex - px, ay + t * ey - py
    return dx * dx + dy * dy


@numba.njit(cache=True, nogil=True)
def free_cells(
    free: BoolArray, walls: FloatArray, n_walls: IntArray, origin: FloatArray,
    dims: IntArray, cell: float, clearance: float,
) -> None:
    """Fill ``free (K, NX, NY)``: cell centres at least ``clearance`` [m] from every wall.

    Args:
        free: output; cells beyond an env's ``dims`` are set False.
        walls: ``(K, W, 4)`` wall segments (the first ``n_walls[k]`` used).
        n_walls: ``(K,)``.
        origin: ``(K, 2)`` the grid's lower-left corner [m] (the world's ``xmin, ymin``).
        dims: ``(K, 2)`` ``(nx, ny)`` of each env's grid (``<= (NX, NY)``).
        cell: cell size [m].
        clearance: [m].
    """
    c2 = clearance * clearance
    for k in range(free.shape[0]):
        for i in range(free.shape[1]):
            for j in range(free.shape[2]):
                if i >= dims[k, 0] or j >= dims[k, 1]:
                    free[k, i, j] = False
                    continue
                px = origin[k, 0] + (i + 0.5) * cell
                py = origin[k, 1] + (j + 0.5) * cell
                ok = True
                for w in range(n_walls[k]):
                    if _seg_dist2(px, py, walls[k, w]) < c2:
                        ok = False
                        break
                free[k, i, j] = ok


@numba.njit(cache=True, nogil=True)
def _update_explored(
    explored: BoolArray, pose: FloatArray, walls: FloatArray, n_walls: int,
    ox: float, oy: float, nx: int, ny: int, cell: float, rng: float, fov: float,
) -> None:
    # line of sight from VIS_RAYS rays: a cell is visible when nearer than the wall hit in its
    # bearing bin (cheaper than a segment test per cell against every wall)
    nb = VIS_RAYS
    hit = np.empty(nb)
    for r in range(nb):
        phi = pose[2] + 2.0 * math.pi * (r + 0.5) / nb - math.pi
        hit[r] = _ray(pose[0], pose[1], phi, walls, n_walls, rng + cell)
    r = math.ceil(rng / cell) + 1
    ci = math.floor((pose[0] - ox) / cell)
    cj = math.floor((pose[1] - oy) / cell)
    near2 = max(1.0, cell) ** 2
    rng2 = rng * rng
    for i in range(max(0, ci - r), min(nx, ci + r + 1)):
        for j in range(max(0, cj - r), min(ny, cj + r + 1)):
            if explored[i, j]:
                continue
            px = ox + (i + 0.5) * cell
            py = oy + (j + 0.5) * cell
            dx, dy = px - pose[0], py - pose[1]
            d2 = dx * dx + dy * dy
            if d2 <= near2:
                explored[i, j] = True
                continue
            if d2 > rng2:
                continue
            b = math.atan2(dy, dx) - pose[2]
            b = (b + math.pi) % (2.0 * math.pi) - math.pi
            if abs(b) > 0.5 * fov:
                continue
            rb = min(int((b + math.pi) / (2.0 * math.pi) * nb), nb - 1)
            if math.sqrt(d2) < hit[rb]:
                explored[i, j] = True


@numba.njit(cache=True, nogil=True)
def _ray(px: float, py: float, phi: float, walls: FloatArray, n: int, rmax: float) -> float:
    dx, dy = math.cos(phi), math.sin(phi)
    best = rmax
    for w in range(n):
        ax, ay = walls[w, 0], walls[w, 1]
        ex, ey = walls[w, 2] - ax, walls[w, 3] - ay
        den = dx * ey - dy * ex
        if abs(den) <= 1e-12:
            continue
        apx, apy = ax - px, ay - py
        t = (apx * ey - apy * ex) / den
        u = (apx * dy - apy * dx) / den
        if t >= 0.0 and 0.0 <= u <= 1.0 and t < best:
            best = t
    return best


@numba.njit(cache=True, nogil=True)
def _bfs_frontier(
    free: BoolArray, explored: BoolArray, nx: int, ny: int, start: int, blocked: BoolArray,
    dist: IntArray, parent: IntArray, queue: IntArray,
) -> int:
    """BFS over free cells from ``start``; the first unexplored free cell reached (or -1).
    ``blocked`` cells are not entered; ``dist``/``parent`` are filled for visited cells."""
    for q in range(nx * ny):
        dist[q] = -1
    head = 0
    tail = 0
    dist[start] = 0
    parent[start] = -1
    queue[tail] = start
    tail += 1
    while head < tail:
        c = queue[head]
        head += 1
        i, j = c // ny, c % ny
        if not explored[i, j]:
            return c
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                a, b = i + di, j + dj
                if a < 0 or b < 0 or a >= nx or b >= ny:
                    continue
                q = a * ny + b
                if dist[q] >= 0 or not free[a, b] or blocked[q]:
                    continue
                dist[q] = dist[c] + 1
                parent[q] = c
                queue[tail] = q
                tail += 1
    return -1


@numba.njit(cache=True, nogil=True)
def _nearest_free(free: BoolArray, nx: int, ny: int, x: float, y: float, ox: float, oy: float,
                  cell: float, radius: float) -> int:
    ci = min(max(math.floor((x - ox) / cell), 0), nx - 1)
    cj = min(max(math.floor((y - oy) / cell), 0), ny - 1)
    if free[ci, cj]:
        return ci * ny + cj
    r = math.ceil(radius / cell)
    best = -1
    bd = radius * radius
    for i in range(max(0, ci - r), min(nx, ci + r + 1)):
        for j in range(max(0, cj - r), min(ny, cj + r + 1)):
            if not free[i, j]:
                continue
            dx = ox + (i + 0.5) * cell - x
            dy = oy + (j + 0.5) * cell - y
            d = dx * dx + dy * dy
            if d <= bd:
                bd = d
                best = i * ny + j
    return best


@numba.njit(cache=True, nogil=True)
def _frontier_cue(
    out: FloatArray, o: int, target: int, dist: IntArray, parent: IntArray, ny: int,
    pose: FloatArray, ox: float, oy: float, cell: float, look_steps: int, extra: float,
    dmax: float,
) -> None:
    if target < 0:
        out[o] = 0.0
        out[o + 1] = 0.0
        out[o + 2] = dmax
        out[o + 3] = 0.0
        return
    c = target
    while parent[c] >= 0 and dist[c] > look_steps:
        c = parent[c]
    px = ox + (c // ny + 0.5) * cell
    py = oy + (c % ny + 0.5) * cell
    b = math.atan2(py - pose[1], px - pose[0]) - pose[2]
    out[o] = math.cos(b)
    out[o + 1] = math.sin(b)
    out[o + 2] = min(dist[target] * cell + extra, dmax)
    out[o + 3] = 1.0


@numba.njit(cache=True, nogil=True)
def observe(
    out: FloatArray, explored: BoolArray, free: BoolArray, origin: FloatArray, dims: IntArray,
    walls: FloatArray, n_walls: IntArray, pose_mean: FloatArray, pose_cov: FloatArray,
    lm_means: FloatArray, lm_covs: FloatArray, seen: BoolArray, ess_frac: FloatArray,
    motion: FloatArray, starts: IntArray, lo: FloatArray, hi: FloatArray,
    n_landmarks: int, n_rays: int, ray_range: float, cell: float, explore_range: float,
    fov: float, lookahead: float, n_sectors: int, coverage_radius: float,
    true_pose: FloatArray, n_proximity: int, proximity_range: float,
) -> None:
    """Update the explored grids from the estimated poses and write the observations.

    Shapes (``K`` envs, ``F`` landmark slots, ``W`` wall slots, grids ``(NX, NY)``):

    Args:
        out: ``(K, D)`` output, the flat observation in :func:`keys` order (offsets ``starts``),
            NaN set to 0 and clipped to ``[lo, hi]``.
        explored: ``(K, NX, NY)`` bool, updated in place (cleared by the caller at reset).
        free: ``(K, NX, NY)`` bool from :func:`free_cells`.
        origin: ``(K, 2)`` grid corners [m]; dims ``(K, 2)`` grid shapes.
        walls: ``(K, W, 4)`` [m]; n_walls ``(K,)``.
        pose_mean: ``(K, 3)`` estimated poses; pose_cov ``(K, 3, 3)``.
        lm_means: ``(K, F, 2)`` [m]; lm_covs ``(K, F, 2, 2)``; seen ``(K, F)``.
        ess_frac: ``(K,)`` ESS / N.
        motion: ``(K, 2)`` applied speed / max speed and steering / its limit.
        starts, lo, hi: :func:`layout`.
        n_landmarks .. coverage_radius: :class:`EgoParams` (``explore_range`` resolved) and
            ``fov`` [rad], the sensor's field of view.
        true_pose: ``(K, 3)`` true poses, read only by the proximity ring; n_proximity,
            proximity_range: :class:`EgoParams` (``n_proximity = 0``: no ring, ``starts`` has
            one offset per key of :data:`KEYS`).
    """
    if n_proximity > 0 and starts.shape[0] < 8:
        raise ValueError("observe: n_proximity > 0 needs the ring's offset in starts (layout(p))")
    K = out.shape[0]
    NX, NY = free.shape[1], free.shape[2]
    dist = np.empty(NX * NY, dtype=np.int64)
    parent = np.empty(NX * NY, dtype=np.int64)
    queue = np.empty(NX * NY, dtype=np.int64)
    blocked = np.zeros(NX * NY, dtype=np.bool_)
    F = seen.shape[1]
    d2s = np.empty(F)
    order = np.empty(F, dtype=np.int64)
    s_std, s_ess, s_lm, s_ray, s_fr, s_cov, s_mot = (
        starts[0], starts[1], starts[2], starts[3], starts[4], starts[5], starts[6]
    )
    look_steps = max(1, round(lookahead / cell))
    for k in range(K):
        pose = pose_mean[k]
        x, y, th = pose[0], pose[1], pose[2]
        c, s = math.cos(th), math.sin(th)
        cc, ss, cs = c * c, s * s, c * s
        nx, ny = dims[k, 0], dims[k, 1]
        ox, oy = origin[k, 0], origin[k, 1]
        nw = n_walls[k]
        o = out[k]
        # pose std in the robot frame
        pa, pb, pd = pose_cov[k, 0, 0], pose_cov[k, 0, 1], pose_cov[k, 1, 1]
        ff = cc * pa + ss * pd + 2.0 * cs * pb
        ll = (pa + pd) - ff
        o[s_std] = math.sqrt(ff) if ff > 0.0 else 0.0
        o[s_std + 1] = math.sqrt(ll) if ll > 0.0 else 0.0
        o[s_std + 2] = math.sqrt(pose_cov[k, 2, 2]) if pose_cov[k, 2, 2] > 0.0 else 0.0
        o[s_ess] = ess_frac[k]
        # k nearest mapped landmarks
        m = 0
        for q in range(F):
            if seen[k, q]:
                dx = lm_means[k, q, 0] - x
                dy = lm_means[k, q, 1] - y
                d2s[m] = dx * dx + dy * dy
                order[m] = q
                m += 1
        idx = np.argsort(d2s[:m])
        for slot in range(n_landmarks):
            b0 = s_lm + LANDMARK_FIELDS * slot
            if slot >= m:
                for f in range(LANDMARK_FIELDS):
                    o[b0 + f] = 0.0
                continue
            q = order[idx[slot]]
            dx = lm_means[k, q, 0] - x
            dy = lm_means[k, q, 1] - y
            o[b0] = dx * c + dy * s
            o[b0 + 1] = -dx * s + dy * c
            la, lb, ld = lm_covs[k, q, 0, 0], lm_covs[k, q, 0, 1], lm_covs[k, q, 1, 1]
            lf = cc * la + ss * ld + 2.0 * cs * lb
            lq = (la + ld) - lf
            o[b0 + 2] = math.sqrt(lf) if lf > 0.0 else 0.0
            o[b0 + 3] = math.sqrt(lq) if lq > 0.0 else 0.0
            o[b0 + 4] = 1.0
        # wall ranges from the estimated pose
        for r in range(n_rays):
            o[s_ray + r] = _ray(x, y, th + 2.0 * math.pi * r / n_rays, walls[k], nw, ray_range)
        # explored grid, then the frontier cues
        _update_explored(explored[k], pose, walls[k], nw, ox, oy, nx, ny, cell, explore_range, fov)
        here = _nearest_free(free[k], nx, ny, x, y, ox, oy, cell, 1.5)
        dmax = hi[s_fr + 2]
        if here < 0:
            _frontier_cue(o, s_fr, -1, dist, parent, ny, pose, ox, oy, cell, 0, 0.0, dmax)
            _frontier_cue(o, s_fr + 4, -1, dist, parent, ny, pose, ox, oy, cell, 0, 0.0, dmax)
        else:
            t = _bfs_frontier(free[k], explored[k], nx, ny, here, blocked, dist, parent, queue)
            _frontier_cue(o, s_fr, t, dist, parent, ny, pose, ox, oy, cell, look_steps, 0.0,
                          dmax)
            ax_, ay_ = x + lookahead * 0.5 * c, y + lookahead * 0.5 * s
            ahead = _nearest_free(free[k], nx, ny, ax_, ay_, ox, oy, cell, 0.25 * lookahead)
            if ahead < 0 or ahead == here:
                _frontier_cue(o, s_fr + 4, -1, dist, parent, ny, pose, ox, oy, cell, 0, 0.0,
                              dmax)
            else:
                # block the robot's cell and the cells behind it within 2 lookahead
                rb = math.ceil(2.0 * lookahead / cell) + 1
                hi_, hj = here // ny, here % ny
                blocked[here] = True
                for i in range(max(0, hi_ - rb), min(nx, hi_ + rb + 1)):
                    for j in range(max(0, hj - rb), min(ny, hj + rb + 1)):
                        dx = ox + (i + 0.5) * cell - x
                        dy = oy + (j + 0.5) * cell - y
                        if dx * dx + dy * dy <= 4.0 * lookahead * lookahead and dx * c + dy * s < 0:
                            blocked[i * ny + j] = True
                blocked[ahead] = False
                t2 = _bfs_frontier(free[k], explored[k], nx, ny, ahead, blocked, dist, parent,
                                   queue)
                _frontier_cue(o, s_fr + 4, t2, dist, parent, ny, pose, ox, oy, cell,
                              look_steps, 0.5 * lookahead, dmax)
                for q in range(nx * ny):
                    blocked[q] = False
        # unexplored fraction per sector
        rc = math.ceil(coverage_radius / cell) + 1
        ci = math.floor((x - ox) / cell)
        cj = math.floor((y - oy) / cell)
        tot = np.zeros(n_sectors)
        une = np.zeros(n_sectors)
        r2 = coverage_radius * coverage_radius
        for i in range(max(0, ci - rc), min(nx, ci + rc + 1)):
            for j in range(max(0, cj - rc), min(ny, cj + rc + 1)):
                if not free[k, i, j]:
                    continue
                dx = ox + (i + 0.5) * cell - x
                dy = oy + (j + 0.5) * cell - y
                if dx * dx + dy * dy > r2:
                    continue
                b = math.atan2(dy, dx) - th + math.pi / n_sectors
                b = b % (2.0 * math.pi)
                sec = min(int(b / (2.0 * math.pi) * n_sectors), n_sectors - 1)
                tot[sec] += 1.0
                if not explored[k, i, j]:
                    une[sec] += 1.0
        for sec in range(n_sectors):
            o[s_cov + sec] = une[sec] / tot[sec] if tot[sec] > 0 else 0.0
        o[s_mot] = motion[k, 0]
        o[s_mot + 1] = motion[k, 1]
        # proximity ring from the true pose
        if n_proximity > 0:
            s_px = starts[7]
            tx, ty, tth = true_pose[k, 0], true_pose[k, 1], true_pose[k, 2]
            for r in range(n_proximity):
                o[s_px + r] = _ray(tx, ty, tth + 2.0 * math.pi * r / n_proximity, walls[k], nw,
                                   proximity_range)
        for i in range(o.shape[0]):
            v = o[i]
            if math.isnan(v):
                v = 0.0
            o[i] = min(max(v, lo[i]), hi[i])


def wall_mismatch(obs: dict[str, Any], proximity_range: float) -> float:
    """A lost signal [m]: the mean over the rays of ``|min(wall_ranges, r_p) - proximity|``.

    ``wall_ranges`` are the ranges to the known walls from the *estimated* pose, ``proximity``
    the ring's ranges to the real walls from the *true* pose, along the same angles from the
    heading when both have the same ray count; ``r_p`` is the ring's cap
    (``EgoParams.proximity_range``). Zero when the estimate is right; it grows with the
    estimate's error. Measured on the shipped policy's steps
    (``docs/results/exploration/lost_signal.md``): Spearman 0.80 with the true position error,
    against 0.20 for the filter's own position std, and above 0.3 m a step's error exceeds
    0.5 m in 97% of cases.

    Args:
        obs: one egocentric observation with the ring (keys ``wall_ranges`` ``(n,)`` and
            ``proximity`` ``(n,)``).
        proximity_range: ``r_p`` [m].

    Raises:
        ValueError: a key is missing, or the two ray counts differ (their angles would not
            match).
    """
    if "wall_ranges" not in obs or PROXIMITY_KEY not in obs:
        raise ValueError(
            "wall_mismatch: needs the egocentric observation with the proximity ring "
            f"(keys 'wall_ranges' and {PROXIMITY_KEY!r})"
        )
    est = np.asarray(obs["wall_ranges"], dtype=np.float64).reshape(-1)
    ring = np.asarray(obs[PROXIMITY_KEY], dtype=np.float64).reshape(-1)
    if est.shape != ring.shape:
        raise ValueError(
            f"wall_mismatch: {est.size} wall rays but {ring.size} ring rays; set "
            "config['egocentric']['n_proximity'] equal to 'n_rays' so their angles match"
        )
    return float(np.mean(np.abs(np.minimum(est, float(proximity_range)) - ring)))


__all__ = [
    "KEYS",
    "LANDMARK_FIELDS",
    "PROXIMITY_KEY",
    "EgoParams",
    "Layout",
    "bounds",
    "free_cells",
    "grid_shape",
    "keys",
    "layout",
    "observation_space",
    "observe",
    "sizes",
    "wall_mismatch",
]
