"""Worlds: bounds, wall segments, point landmarks and named routes.

A :class:`World` is immutable (a frozen dataclass holding read-only arrays). Worlds are stored as
JSON, with these top-level keys (units: metres and radians)::

    {
      "name": "paper",                       # str, required
      "description": "...",                  # str, optional
      "bounds": [xmin, xmax, ymin, ymax],    # required, xmin < xmax, ymin < ymax
      "walls": [[x1, y1, x2, y2], ...],      # required (may be empty), non-degenerate segments
      "landmarks": [[x, y], ...],            # required, >= 1; the id of a landmark is its row
      "routes": {"lap": [[x, y], ...]},      # required, >= 1 route of >= 2 waypoints
      "start_pose": [x, y, theta]            # optional: one pose for every route, or
                 | {"lap": [x, y, theta]},   #   a pose per route (missing routes: derived)
      "points": {"A": [x, y], ...}           # optional named places (for plots and tests)
    }

:func:`load_world` validates strictly: any malformed field raises ``ValueError`` naming it
(``"walls[3]: expected 4 numbers"``, ``"landmarks: NaN"``, ``"routes.lap: fewer than 2 waypoints"``,
unknown top-level keys, points outside the bounds, a route leg that crosses a wall).

Built-in worlds live in ``grr_env/worlds/*.json`` (:func:`available_worlds`).

The ``paper`` world
-------------------
The paper's Fig. 4 world, re-drawn (the figure's exact plan is not published, so the geometry is
ours, decided once before any filter was run): a 25 m x 37 m floor (``x`` in [0, 25], ``y`` in
[0, 37]) with two concentric ring corridors 2.5 m wide joined by one connector corridor.

* **Outer loop**: the ring between the building's outer walls and the rectangle
  [2.5, 22.5] x [2.5, 34.5]; centre line the rectangle x = 1.25 / 23.75, y = 1.25 / 35.75
  (114 m around).
* **Inner loop**: the ring between the rectangle [7.5, 17.5] x [9.5, 27.5] and the solid core
  [10, 15] x [12, 25]; centre line x = 8.75 / 16.25, y = 10.75 / 26.25 (46 m around).
* **Connector**: x in [11.25, 13.75], from the outer ring's bottom corridor (y = 2.5) to the inner
  ring's bottom corridor (y = 9.5); the blocks between the rings are closed rooms.
* **Landmarks**: 50 point features 0.25 m inside the corridor walls, alternating sides along each
  corridor: 32 around the outer loop (one every 3.56 m of centre line), 14 around the inner loop
  (one every 3.29 m), 4 in the connector. Ids 0-31 outer, 32-45 inner, 46-49 connector.
* **Route ``lap``** (177 m of waypoints, 175 m driven): start **A** = (10, 10.75) heading east
  on the inner ring's bottom corridor; once round the inner loop anticlockwise, back past A where
  the inner loop closes (**B** = (11.25, 10.75)); south through the connector; once round the
  outer loop anticlockwise, closing it on the bottom corridor (**C** = (11.25, 1.25)); north
  through the connector and west, ending at A. Waypoints follow the corridor centre lines every
  0.5 m, the corners rounded with radius 1.25 m (half the corridor width: the arc keeps 1.25 m
  from the wall corner it turns around).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.random import Generator
from numpy.typing import NDArray

from grr_env.geometry import (
    min_wall_distance,
    path_crosses_walls,
    point_in_rects,
    polyline_length,
    round_corners,
    segments_intersect,
)

FloatArray = NDArray[np.float64]

WORLD_KEYS: tuple[str, ...] = (
    "name",
    "description",
    "bounds",
    "walls",
    "landmarks",
    "routes",
    "start_pose",
    "points",
)
_REQUIRED_KEYS: tuple[str, ...] = ("name", "bounds", "walls", "landmarks", "routes")


def _readonly(a: FloatArray) -> FloatArray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


def _number_array(value: Any, field_name: str, width: int | None, min_rows: int = 0) -> FloatArray:
    """Parse a list of numbers (``width is None``) or a list of ``width``-lists into floats."""
    if width is None:
        if not isinstance(value, list | tuple | np.ndarray):
            raise ValueError(
                f"{field_name}: expected a list of numbers, got {type(value).__name__}"
            )
        items = list(value)
        for i, v in enumerate(items):
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise ValueError(f"{field_name}[{i}]: expected a number, got {v!r}")
        arr = np.asarray(items, dtype=np.float64)
    else:
        if not isinstance(value, list | tuple | np.ndarray):
            raise ValueError(f"{field_name}: expected a list, got {type(value).__name__}")
        rows = list(value)
        if len(rows) < min_rows:
            raise ValueError(f"{field_name}: expected at least {min_rows} entries, got {len(rows)}")
        for i, row in enumerate(rows):
            ok = isinstance(row, list | tuple | np.ndarray) and len(row) == width
            if ok:
                ok = all(
                    not isinstance(v, bool)
                    and isinstance(v, int | float | np.integer | np.floating)
                    for v in row
                )
            if not ok:
                raise ValueError(f"{field_name}[{i}]: expected {width} numbers, got {row!r}")
        arr = np.asarray(rows, dtype=np.float64).reshape(len(rows), width)
    if np.isnan(arr).any():
        raise ValueError(f"{field_name}: NaN")
    if not np.isfinite(arr).all():
        raise ValueError(f"{field_name}: infinite value")
    return arr


@dataclass(frozen=True, eq=False)
class World:
    """A 2-D indoor world.

    Attributes:
        name: world name.
        bounds: ``(xmin, xmax, ymin, ymax)`` [m]; everything lies inside.
        walls: ``(W, 4)`` wall segments ``(x1, y1, x2, y2)`` [m].
        landmarks: ``(F, 2)`` point landmark positions [m]; the id of a landmark is its row.
        routes: route name -> ``(K, 2)`` waypoints [m], ``K >= 2``.
        start_poses: route name -> ``(3,)`` start pose ``(x [m], y [m], theta [rad])`` for the
            routes that give one (see :meth:`start_pose`).
        points: named places -> ``(2,)`` [m] (e.g. the paper's A, B, C).
        description: free text (the geometry and its reasoning).
    """

    name: str
    bounds: tuple[float, float, float, float]
    walls: FloatArray
    landmarks: FloatArray
    routes: dict[str, FloatArray]
    start_poses: dict[str, FloatArray] = field(default_factory=dict)
    points: dict[str, FloatArray] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        # normalise and freeze the arrays, then validate the whole world
        object.__setattr__(self, "bounds", tuple(float(b) for b in self.bounds))
        object.__setattr__(self, "walls", _readonly(np.asarray(self.walls).reshape(-1, 4)))
        object.__setattr__(self, "landmarks", _readonly(self.landmarks))
        object.__setattr__(self, "routes", {k: _readonly(v) for k, v in self.routes.items()})
        object.__setattr__(
            self, "start_poses", {k: _readonly(v) for k, v in self.start_poses.items()}
        )
        object.__setattr__(self, "points", {k: _readonly(v) for k, v in self.points.items()})
        self._validate()

    # ----------------------------------------------------------------------------------------
    @property
    def n_landmarks(self) -> int:
        """Number of landmarks ``F``."""
        return int(self.landmarks.shape[0])

    @property
    def size(self) -> tuple[float, float]:
        """``(width, height)`` [m] of the bounds."""
        xmin, xmax, ymin, ymax = self.bounds
        return xmax - xmin, ymax - ymin

    def route(self, name: str) -> FloatArray:
        """``(K, 2)`` waypoints of a route; ``ValueError`` listing the valid names."""
        if name not in self.routes:
            raise ValueError(
                f"unknown route {name!r} in world {self.name!r}; valid: {', '.join(self.routes)}"
            )
        return self.routes[name]

    def start_pose(self, route: str) -> FloatArray:
        """``(3,)`` start pose for ``route``: the given one, else the first waypoint heading to
        the second."""
        wp = self.route(route)
        if route in self.start_poses:
            return np.array(self.start_poses[route])
        d = wp[1] - wp[0]
        return np.array([wp[0, 0], wp[0, 1], math.atan2(d[1], d[0])])

    def route_length(self, route: str) -> float:
        """Length [m] of the waypoint polyline of ``route`` (from the start pose)."""
        wp = self.route(route)
        start = self.start_pose(route)[:2]
        return polyline_length(np.vstack([start, wp]))

    def wall_distance(self, points: Any) -> FloatArray:
        """``(P,)`` distance [m] from points ``(P, 2)`` to the nearest wall."""
        return min_wall_distance(points, self.walls)

    # ----------------------------------------------------------------------------------------
    def _validate(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise ValueError("description: expected a string")
        b = np.asarray(self.bounds)
        if b.shape != (4,) or not np.isfinite(b).all():
            raise ValueError(f"bounds: expected 4 finite numbers, got {self.bounds!r}")
        xmin, xmax, ymin, ymax = self.bounds
        if not (xmin < xmax and ymin < ymax):
            raise ValueError(f"bounds: need xmin < xmax and ymin < ymax, got {self.bounds!r}")
        for fname, arr, width in (("walls", self.walls, 4), ("landmarks", self.landmarks, 2)):
            if arr.ndim != 2 or arr.shape[1] != width:
                raise ValueError(f"{fname}: expected shape (n, {width}), got {arr.shape}")
            if np.isnan(arr).any():
                raise ValueError(f"{fname}: NaN")
            if not np.isfinite(arr).all():
                raise ValueError(f"{fname}: infinite value")
        seg_len = np.hypot(self.walls[:, 2] - self.walls[:, 0], self.walls[:, 3] - self.walls[:, 1])
        bad = np.flatnonzero(seg_len <= 0)
        if bad.size:
            raise ValueError(f"walls[{bad[0]}]: zero-length segment")
        if self.landmarks.shape[0] == 0:
            raise ValueError("landmarks: at least one landmark is required")
        self._check_inside("walls", self.walls.reshape(-1, 2), pairs=2)
        self._check_inside("landmarks", self.landmarks)
        if not isinstance(self.routes, dict) or not self.routes:
            raise ValueError("routes: at least one route is required")
        for rname, wp in self.routes.items():
            fname = f"routes.{rname}"
            if not isinstance(rname, str) or not rname:
                raise ValueError(f"routes: route names must be non-empty strings, got {rname!r}")
            if wp.ndim != 2 or wp.shape[1] != 2:
                raise ValueError(f"{fname}: expected shape (K, 2), got {wp.shape}")
            if wp.shape[0] < 2:
                raise ValueError(f"{fname}: fewer than 2 waypoints")
            if not np.isfinite(wp).all():
                raise ValueError(f"{fname}: NaN or infinite value")
            self._check_inside(fname, wp)
            if self.walls.shape[0]:
                hits = segments_intersect(wp[:-1], wp[1:], self.walls)
                legs = np.flatnonzero(hits.any(axis=1))
                if legs.size:
                    k = int(legs[0])
                    w = int(np.flatnonzero(hits[k])[0])
                    raise ValueError(f"{fname}[{k}]->[{k + 1}]: leg crosses walls[{w}]")
        for rname, pose in self.start_poses.items():
            fname = f"start_pose.{rname}"
            if rname not in self.routes:
                raise ValueError(f"{fname}: no such route; valid: {', '.join(self.routes)}")
            if pose.shape != (3,) or not np.isfinite(pose).all():
                raise ValueError(f"{fname}: expected 3 finite numbers")
            self._check_inside(fname, pose[None, :2])
            if (
                self.walls.shape[0]
                and path_crosses_walls(pose[:2], self.routes[rname][0], self.walls)[0]
            ):
                raise ValueError(f"{fname}: the way to the first waypoint crosses a wall")
        for pname, pt in self.points.items():
            if not isinstance(pname, str) or not pname:
                raise ValueError(f"points: names must be non-empty strings, got {pname!r}")
            if pt.shape != (2,) or not np.isfinite(pt).all():
                raise ValueError(f"points.{pname}: expected 2 finite numbers")
            self._check_inside(f"points.{pname}", pt[None, :])

    def _check_inside(self, fname: str, pts: FloatArray, pairs: int = 1) -> None:
        xmin, xmax, ymin, ymax = self.bounds
        out = (pts[:, 0] < xmin) | (pts[:, 0] > xmax) | (pts[:, 1] < ymin) | (pts[:, 1] > ymax)
        if out.any():
            i = int(np.flatnonzero(out)[0]) // pairs
            raise ValueError(f"{fname}[{i}]: outside bounds {self.bounds!r}")

    # ----------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (the file format above)."""
        d: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "bounds": list(self.bounds),
            "walls": self.walls.tolist(),
            "landmarks": self.landmarks.tolist(),
            "routes": {k: v.tolist() for k, v in self.routes.items()},
        }
        if self.start_poses:
            d["start_pose"] = {k: v.tolist() for k, v in self.start_poses.items()}
        if self.points:
            d["points"] = {k: v.tolist() for k, v in self.points.items()}
        return d

    @classmethod
    def from_dict(cls, data: Any) -> World:
        """Build and validate a world from the JSON structure (``ValueError`` naming the field)."""
        if not isinstance(data, dict):
            raise ValueError(f"world: expected a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(WORLD_KEYS))
        if unknown:
            raise ValueError(
                f"unknown top-level key(s) {', '.join(map(repr, unknown))}; "
                f"valid: {', '.join(WORLD_KEYS)}"
            )
        missing = [k for k in _REQUIRED_KEYS if k not in data]
        if missing:
            raise ValueError(f"{missing[0]}: missing required field")
        name = data["name"]
        if not isinstance(name, str) or not name:
            raise ValueError(f"name: expected a non-empty string, got {name!r}")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise ValueError("description: expected a string")
        bounds = _number_array(data["bounds"], "bounds", None)
        if bounds.shape != (4,):
            raise ValueError(f"bounds: expected 4 numbers, got {len(bounds)}")
        walls = _number_array(data["walls"], "walls", 4)
        landmarks = _number_array(data["landmarks"], "landmarks", 2, min_rows=1)
        routes_in = data["routes"]
        if not isinstance(routes_in, dict) or not routes_in:
            raise ValueError("routes: expected an object with at least one route")
        routes: dict[str, FloatArray] = {}
        for rname, wp in routes_in.items():
            arr = _number_array(wp, f"routes.{rname}", 2)
            if arr.shape[0] < 2:
                raise ValueError(f"routes.{rname}: fewer than 2 waypoints")
            routes[str(rname)] = arr
        start_poses: dict[str, FloatArray] = {}
        sp = data.get("start_pose")
        if sp is not None:
            if isinstance(sp, dict):
                for rname, pose in sp.items():
                    arr = _number_array(pose, f"start_pose.{rname}", None)
                    if arr.shape != (3,):
                        raise ValueError(f"start_pose.{rname}: expected 3 numbers")
                    start_poses[str(rname)] = arr
            else:
                arr = _number_array(sp, "start_pose", None)
                if arr.shape != (3,):
                    raise ValueError("start_pose: expected 3 numbers or an object of them")
                start_poses = {r: arr for r in routes}
        points: dict[str, FloatArray] = {}
        pts = data.get("points")
        if pts is not None:
            if not isinstance(pts, dict):
                raise ValueError("points: expected an object of name -> [x, y]")
            for pname, pt in pts.items():
                arr = _number_array(pt, f"points.{pname}", None)
                if arr.shape != (2,):
                    raise ValueError(f"points.{pname}: expected 2 numbers")
                points[str(pname)] = arr
        return cls(
            name=name,
            bounds=(float(bounds[0]), float(bounds[1]), float(bounds[2]), float(bounds[3])),
            walls=walls,
            landmarks=landmarks,
            routes=routes,
            start_poses=start_poses,
            points=points,
            description=description,
        )

    def to_json(self, path: str | Path | None = None) -> str:
        """The JSON text; also written to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=1)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, World):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


# --------------------------------------------------------------------------------------------
def available_worlds() -> list[str]:
    """Names of the built-in worlds (``grr_env/worlds/*.json``), sorted."""
    folder = resources.files("grr_env") / "worlds"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


def load_world(name_or_path: str | Path | World) -> World:
    """A built-in world by name, or a world JSON file by path (a :class:`World` passes through).

    Raises:
        ValueError: unknown name (listing the built-in ones) or a malformed file (naming the field).
        FileNotFoundError: a path that does not exist.
    """
    if isinstance(name_or_path, World):
        return name_or_path
    text: str
    source = str(name_or_path)
    if isinstance(name_or_path, str) and name_or_path in available_worlds():
        text = (resources.files("grr_env") / "worlds" / f"{name_or_path}.json").read_text()
    else:
        path = Path(name_or_path)
        looks_like_path = path.suffix == ".json" or path.exists() or len(path.parts) > 1
        if not looks_like_path:
            raise ValueError(
                f"unknown world {source!r}; built-in worlds: {', '.join(available_worlds())} "
                "(or give the path of a .json file)"
            )
        if not path.exists():
            raise FileNotFoundError(f"world file not found: {source}")
        text = path.read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not valid JSON ({exc})") from exc
    try:
        return World.from_dict(data)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


# --------------------------------------------------------------------------------------------
# random worlds
def walls_from_free_cells(
    free: NDArray[np.bool_], cell: float, origin: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """Wall segments bounding the free cells of an occupancy grid.

    Args:
        free: ``(nx, ny)`` bool grid; ``free[i, j]`` is the cell
            ``[x0 + i*cell, x0 + (i+1)*cell] x [y0 + j*cell, y0 + (j+1)*cell]``. Cells outside
            the grid count as occupied.
        cell: cell size [m].
        origin: ``(x0, y0)`` [m], the grid's lower-left corner.

    Returns:
        ``(W, 4)`` maximal axis-aligned segments on the cell edges between free and occupied cells.
    """
    f = np.pad(np.asarray(free, dtype=bool), 1, constant_values=False)
    x0, y0 = float(origin[0]), float(origin[1])
    segs: list[tuple[float, float, float, float]] = []
    # padded cell I spans [x0 + (I-1) cell, x0 + I cell]
    h = f[:, :-1] != f[:, 1:]  # (nx+2, ny+1): edge between padded rows J and J+1, at y0 + J cell
    for j in range(h.shape[1]):
        y = y0 + j * cell
        for a, b in _runs(h[:, j]):
            segs.append((x0 + (a - 1) * cell, y, x0 + (b - 1) * cell, y))
    v = f[:-1, :] != f[1:, :]  # (nx+1, ny+2): edge between padded columns I and I+1, at x0 + I cell
    for i in range(v.shape[0]):
        x = x0 + i * cell
        for a, b in _runs(v[i, :]):
            segs.append((x, y0 + (a - 1) * cell, x, y0 + (b - 1) * cell))
    return np.asarray(segs, dtype=np.float64).reshape(-1, 4)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Maximal runs of True in ``mask`` as ``(start, end)`` index pairs (end exclusive)."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def random_world(
    rng: Generator,
    *,
    size_range: tuple[float, float] = (15.0, 35.0),
    corridor_width_range: tuple[float, float] = (2.0, 3.0),
    n_landmarks_range: tuple[int, int] = (20, 50),
    notch_probability: float = 0.5,
    cross_probability: float = 0.5,
    wall_offset: float = 0.25,
    min_landmark_separation: float = 1.0,
    name: str | None = None,
    mirror_probability: float = 0.0,
) -> World:
    """A random corridor world for training generalisation, drawn from ``rng`` only.

    The free space is a ring corridor around a rectangle whose corners may be notched (an L-, U-
    or plus-like rectilinear loop), optionally with a straight cross corridor that splits the ring
    into two loops. Dimensions are multiples of 0.25 m. Walls bound the free space (built from a
    0.25 m occupancy grid, merged into maximal segments). Landmarks sit ``wall_offset`` inside
    the walls at random places along them, at least ``min_landmark_separation`` apart. The route
    ``lap`` drives every corridor on its centre line, corners rounded with half the corridor
    width, and returns to its start: once round the ring from the middle of its longest side, or,
    with a cross corridor, right part of the ring -> cross corridor -> left part of the ring
    (clockwise) -> cross corridor again, from and to the cross corridor's bottom junction.

    Args:
        rng: the only source of randomness (one seed, one world).
        size_range: range of the outer width and height [m].
        corridor_width_range: range of the corridor width [m].
        n_landmarks_range: inclusive range of the landmark count.
        notch_probability: chance that each corner of the ring is notched.
        cross_probability: chance of a cross corridor.
        wall_offset: landmark distance from its wall [m].
        min_landmark_separation: minimum distance between landmarks [m].
        name: world name (default ``"random"``).
        mirror_probability: chance that the world is mirrored left-right (``x -> width - x``;
            headings ``theta -> pi - theta``), which reverses the lap's sense of rotation. The
            unmirrored lap always runs the same way round, so a policy trained on it can learn a
            turning bias; with ``0.5`` both senses are equally likely. With ``0`` (default) no
            extra random number is drawn, so the worlds are those of before the option.

    Returns:
        A validated :class:`World` with one route, ``lap``.
    """
    if not isinstance(rng, Generator):
        raise TypeError(f"rng: expected numpy.random.Generator, got {type(rng).__name__}")
    lo, hi = size_range
    if not (0 < lo <= hi):
        raise ValueError(f"size_range: need 0 < lo <= hi, got {size_range}")
    wlo, whi = corridor_width_range
    if not (0 < wlo <= whi) or 4 * whi > lo:
        raise ValueError(
            "corridor_width_range: need 0 < lo <= hi <= size_range[0] / 4, "
            f"got {corridor_width_range}"
        )
    nlo, nhi = n_landmarks_range
    if not (1 <= nlo <= nhi):
        raise ValueError(f"n_landmarks_range: need 1 <= lo <= hi, got {n_landmarks_range}")
    mp = mirror_probability
    if isinstance(mp, bool) or not isinstance(mp, int | float) or not 0.0 <= mp <= 1.0:
        raise ValueError(f"mirror_probability: expected a number in [0, 1], got {mp!r}")
    q = 0.25  # grid quantum [m]

    def snap(v: float) -> float:
        return float(round(v / q) * q)

    width = snap(rng.uniform(lo, hi))
    height = snap(rng.uniform(lo, hi))
    cw = snap(rng.uniform(wlo, whi))
    half = cw / 2
    # centre-line rectangle
    x0, x1, y0, y1 = half, width - half, half, height - half
    # notches: per corner, cut (a, b) from the centre-line rectangle; keep straight parts >= 2 cw
    min_leg = 2.0 * cw
    max_nx = (x1 - x0 - min_leg) / 2 - cw
    max_ny = (y1 - y0 - min_leg) / 2 - cw
    notches: list[tuple[float, float] | None] = []
    for _ in range(4):
        if rng.random() < notch_probability and max_nx >= 2 * cw and max_ny >= 2 * cw:
            notches.append((snap(rng.uniform(2 * cw, max_nx)), snap(rng.uniform(2 * cw, max_ny))))
        else:
            notches.append(None)
    # corners anticlockwise from bottom-left: BL, BR, TR, TL
    corners: list[tuple[float, float]] = []
    bl, br, tr, tl = notches
    if bl is None:
        corners.append((x0, y0))
    else:
        corners += [(x0, y0 + bl[1]), (x0 + bl[0], y0 + bl[1]), (x0 + bl[0], y0)]
    if br is None:
        corners.append((x1, y0))
    else:
        corners += [(x1 - br[0], y0), (x1 - br[0], y0 + br[1]), (x1, y0 + br[1])]
    if tr is None:
        corners.append((x1, y1))
    else:
        corners += [(x1, y1 - tr[1]), (x1 - tr[0], y1 - tr[1]), (x1 - tr[0], y1)]
    if tl is None:
        corners.append((x0, y1))
    else:
        corners += [(x0 + tl[0], y1), (x0 + tl[0], y1 - tl[1]), (x0, y1 - tl[1])]
    loop = np.asarray(corners, dtype=np.float64)

    # cross corridor: vertical at x = c between the bottom and top runs of the loop
    cross: tuple[float, float, float] | None = None
    if rng.random() < cross_probability:
        lo_x = x0 + (bl[0] if bl else 0.0) + 2 * cw
        hi_x = x1 - (br[0] if br else 0.0) - 2 * cw
        lo_x = max(lo_x, x0 + (tl[0] if tl else 0.0) + 2 * cw)
        hi_x = min(hi_x, x1 - (tr[0] if tr else 0.0) - 2 * cw)
        if hi_x > lo_x:
            c = snap(rng.uniform(lo_x, hi_x))
            cross = (c, y0, y1)

    # occupancy grid of the free space
    nx, ny = round(width / q), round(height / q)
    xs = (np.arange(nx) + 0.5) * q
    ys = (np.arange(ny) + 0.5) * q
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.zeros((nx, ny), dtype=bool)
    closed = np.vstack([loop, loop[:1]])
    rects = []
    for a, b in itertools.pairwise(closed):
        rects.append(
            (
                min(a[0], b[0]) - half,
                min(a[1], b[1]) - half,
                max(a[0], b[0]) + half,
                max(a[1], b[1]) + half,
            )
        )
    if cross is not None:
        c, ya, yb = cross
        rects.append((c - half, ya - half, c + half, yb + half))
    for r in rects:
        free |= (gx > r[0]) & (gx < r[2]) & (gy > r[1]) & (gy < r[3])
    walls = walls_from_free_cells(free, q)
    rect_arr = np.asarray(rects, dtype=np.float64)

    # landmarks along the walls, offset into the free side
    n_lm = int(rng.integers(nlo, nhi + 1))
    seg = walls
    lengths = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    probs = lengths / lengths.sum()
    lms: list[FloatArray] = []
    attempts = 0
    while len(lms) < n_lm and attempts < 200 * n_lm:
        attempts += 1
        k = int(rng.choice(len(seg), p=probs))
        t = rng.uniform(0.1, 0.9)
        a, b = seg[k, :2], seg[k, 2:]
        p = a + t * (b - a)
        d = (b - a) / lengths[k]
        normal = np.array([-d[1], d[0]])
        for sgn in (1.0, -1.0):
            cand = p + sgn * wall_offset * normal
            if point_in_rects(cand, rect_arr)[0]:
                break
        else:
            continue
        if min_wall_distance(cand, walls)[0] < 0.6 * wall_offset:
            continue
        if lms and np.min(np.hypot(*(np.asarray(lms) - cand).T)) < min_landmark_separation:
            continue
        lms.append(cand)
    landmarks = np.asarray(lms, dtype=np.float64).reshape(-1, 2)
    if landmarks.shape[0] == 0:  # pragma: no cover - needs absurd parameters
        raise ValueError("random_world: could not place any landmark; loosen the parameters")

    # route "lap": every corridor once. Without a cross corridor: once round the ring from the
    # middle of its longest side. With one (junctions Jb on the bottom run, Jt on the top run):
    # Jb -> right part of the ring -> Jt -> cross corridor -> Jb -> left part of the ring
    # (clockwise) -> Jt -> cross corridor -> Jb.
    n_c = loop.shape[0]
    if cross is None:
        legs = np.hypot(*(closed[1:] - closed[:-1]).T)
        k = int(np.argmax(legs))
        start = 0.5 * (closed[k] + closed[k + 1])
        order = np.vstack([start, closed[k + 1 :], closed[1 : k + 1], start])
    else:
        c = cross[0]
        jb, jt = np.array([c, y0]), np.array([c, y1])
        i_b = next(
            i
            for i in range(n_c)
            if loop[i, 1] == y0
            and loop[(i + 1) % n_c, 1] == y0
            and loop[i, 0] < c < loop[(i + 1) % n_c, 0]
        )
        i_t = next(
            i
            for i in range(n_c)
            if loop[i, 1] == y1
            and loop[(i + 1) % n_c, 1] == y1
            and loop[i, 0] > c > loop[(i + 1) % n_c, 0]
        )
        right = [loop[(i_b + 1 + m) % n_c] for m in range((i_t - i_b) % n_c)]
        left = [loop[(i_b - m) % n_c] for m in range((i_b - i_t) % n_c)]
        start = jb
        order = np.vstack([jb, *right, jt, jb, *left, jt, jb])
    routes = {"lap": round_corners(order, half, 0.5)}
    mirrored = mirror_probability > 0 and bool(rng.random() < mirror_probability)
    if mirrored:  # x -> width - x: walls keep their segments, the lap turns the other way
        walls = walls.copy()
        walls[:, [0, 2]] = width - walls[:, [0, 2]]
        landmarks = landmarks.copy()
        landmarks[:, 0] = width - landmarks[:, 0]
        routes = {k: np.column_stack([width - r[:, 0], r[:, 1]]) for k, r in routes.items()}
        start = np.array([width - start[0], start[1]])
    d0 = routes["lap"][1] - routes["lap"][0]
    start_poses = {"lap": np.array([start[0], start[1], math.atan2(d0[1], d0[0])])}
    world = World(
        name=name or "random",
        bounds=(0.0, width, 0.0, height),
        walls=walls,
        landmarks=landmarks,
        routes=routes,
        start_poses=start_poses,
        description=(
            f"random corridor world {width} x {height} m, corridor {cw} m, "
            f"{landmarks.shape[0]} landmarks, cross corridor: {cross is not None}"
            + (", mirrored" if mirrored else "")
        ),
    )
    return world


__all__ = [
    "WORLD_KEYS",
    "World",
    "available_worlds",
    "load_world",
    "random_world",
    "walls_from_free_cells",
]
