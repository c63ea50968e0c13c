"""Vectorised 2-D geometry for worlds made of wall segments.

Walls are segments ``(x1, y1, x2, y2)`` [m] in an array of shape ``(W, 4)``; points are ``(P, 2)``.
Every function here is one batched numpy expression over all pairs (no Python loop over walls or
points), so the sensor's occlusion test (rays robot -> landmark against all walls) and the robot's
collision test (distance to all walls, motion segment against all walls) stay cheap.

Intersection is *closed*: segments that touch (an endpoint on the other segment) or overlap
collinearly count as intersecting, so a ray that grazes a wall corner is blocked and a robot that
touches a wall has collided.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _as_points(a: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name}: expected shape (P, 2) or (2,), got {np.shape(a)}")
    return arr


def _as_segments(a: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 4:
        arr = arr[None, :]
    if arr.ndim == 2 and arr.shape[0] == 0:
        return arr.reshape(0, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"{name}: expected shape (W, 4), got {np.shape(a)}")
    return arr


def segments_intersect(p1: ArrayLike, p2: ArrayLike, segments: ArrayLike) -> BoolArray:
    """Which segments ``p1[a] -> p2[a]`` meet which wall segments.

    Orientation test without division: segments ``a`` and ``b`` meet iff each one's endpoints are
    not strictly on the same side of the other's line and their bounding boxes overlap (the box
    test settles the collinear case; a zero-length segment meets a wall iff it lies on it).

    Args:
        p1: ``(A, 2)`` (or ``(2,)``) segment starts [m].
        p2: ``(A, 2)`` (or ``(2,)``) segment ends [m].
        segments: ``(W, 4)`` wall segments ``(x1, y1, x2, y2)`` [m].

    Returns:
        ``(A, W)`` bool, closed intersection (touching and collinear overlap count).
    """
    a0 = _as_points(p1, "p1")
    a1 = _as_points(p2, "p2")
    if a0.shape != a1.shape:
        raise ValueError(f"p1 and p2 must have the same shape, got {a0.shape} and {a1.shape}")
    s = _as_segments(segments, "segments")
    ax0, ay0 = a0[:, 0:1], a0[:, 1:2]
    ax1, ay1 = a1[:, 0:1], a1[:, 1:2]
    bx0, by0, bx1, by1 = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
    rx, ry = ax1 - ax0, ay1 - ay0  # (A, 1)
    qx, qy = bx1 - bx0, by1 - by0  # (W,)
    # sides of b's endpoints w.r.t. line a, and of a's endpoints w.r.t. line b
    o1 = rx * (by0 - ay0) - ry * (bx0 - ax0)
    o2 = rx * (by1 - ay0) - ry * (bx1 - ax0)
    o3 = qx * (ay0 - by0) - qy * (ax0 - bx0)
    o4 = qx * (ay1 - by0) - qy * (ax1 - bx0)
    meet = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    meet &= np.maximum(np.minimum(ax0, ax1), np.minimum(bx0, bx1)) <= np.minimum(
        np.maximum(ax0, ax1), np.maximum(bx0, bx1)
    )
    meet &= np.maximum(np.minimum(ay0, ay1), np.minimum(by0, by1)) <= np.minimum(
        np.maximum(ay0, ay1), np.maximum(by0, by1)
    )
    return np.asarray(meet, dtype=bool).reshape(a0.shape[0], s.shape[0])


def point_segment_distance(points: ArrayLike, segments: ArrayLike) -> FloatArray:
    """Euclidean distance [m] from each point to each segment, ``(P, W)``.

    Args:
        points: ``(P, 2)`` (or ``(2,)``) points [m].
        segments: ``(W, 4)`` segments [m].
    """
    p = _as_points(points, "points")
    s = _as_segments(segments, "segments")
    if s.shape[0] == 0:
        return np.full((p.shape[0], 0), np.inf)
    a = s[None, :, 0:2]
    ab = (s[:, 2:4] - s[:, 0:2])[None, :, :]
    ap = p[:, None, :] - a
    ab2 = (ab**2).sum(-1)
    t = np.clip((ap * ab).sum(-1) / np.where(ab2 > 0, ab2, 1.0), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.asarray(np.sqrt(((p[:, None, :] - closest) ** 2).sum(-1)), dtype=np.float64)


def min_wall_distance(points: ArrayLike, walls: ArrayLike) -> FloatArray:
    """``(P,)`` distance [m] from each point to its nearest wall (``inf`` with no walls)."""
    d = point_segment_distance(points, walls)
    if d.shape[1] == 0:
        return np.full(d.shape[0], np.inf)
    return np.asarray(d.min(axis=1), dtype=np.float64)


def path_crosses_walls(p_from: ArrayLike, p_to: ArrayLike, walls: ArrayLike) -> BoolArray:
    """``(A,)`` whether each motion segment ``p_from -> p_to`` meets any wall."""
    return np.asarray(segments_intersect(p_from, p_to, walls).any(axis=1), dtype=bool)


@numba.njit(cache=True, nogil=True)
def rays_blocked(origin: FloatArray, targets: FloatArray, segments: FloatArray) -> BoolArray:
    """``(A,)``: does the segment ``origin (2,) -> targets[a]`` meet any of ``segments (W, 4)``?

    The compiled form of ``segments_intersect(origin, targets, segments).any(axis=1)`` (the
    same closed orientation and bounding-box tests, same arithmetic), for the sensor's
    occlusion check; no validation (callers pass finite float64 arrays).
    """
    n_a = targets.shape[0]
    out = np.zeros(n_a, dtype=np.bool_)
    ax0, ay0 = origin[0], origin[1]
    for a in range(n_a):
        ax1, ay1 = targets[a, 0], targets[a, 1]
        for w in range(segments.shape[0]):
            if _meets(ax0, ay0, ax1, ay1, segments[w, 0], segments[w, 1], segments[w, 2],
                      segments[w, 3]):  # fmt: skip
                out[a] = True
                break
    return out


def visible_from(origin: ArrayLike, targets: ArrayLike, walls: ArrayLike) -> BoolArray:
    """``(P,)`` whether the segment ``origin -> targets[i]`` crosses no wall (line of sight)."""
    t = _as_points(targets, "targets")
    o = np.broadcast_to(_as_points(origin, "origin")[0], t.shape)
    return ~path_crosses_walls(o, t, walls)


def point_in_rects(points: ArrayLike, rects: ArrayLike) -> BoolArray:
    """``(P,)`` whether each point lies in any closed rect ``(xmin, ymin, xmax, ymax)``."""
    p = _as_points(points, "points")
    r = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    inside = (
        (p[:, None, 0] >= r[None, :, 0])
        & (p[:, None, 1] >= r[None, :, 1])
        & (p[:, None, 0] <= r[None, :, 2])
        & (p[:, None, 1] <= r[None, :, 3])
    )
    return np.asarray(inside.any(axis=1), dtype=bool)


def polyline_length(points: ArrayLike) -> float:
    """Total length [m] of the polyline through ``(K, 2)`` points."""
    p = _as_points(points, "points")
    if p.shape[0] < 2:
        return 0.0
    return float(np.sqrt((np.diff(p, axis=0) ** 2).sum(-1)).sum())


def round_corners(corners: ArrayLike, radius: float, spacing: float = 0.5) -> FloatArray:
    """Waypoints along a polyline with its interior corners replaced by circular arcs.

    Each interior corner gets an arc of ``radius`` [m] tangent to both legs (the radius shrinks
    where a leg is too short to hold it: at most half of each adjacent leg is used). Straight parts
    and arcs are sampled every ``spacing`` [m] or closer; the first and last corners are kept.

    Args:
        corners: ``(K, 2)`` polyline vertices [m], ``K >= 2``.
        radius: arc radius [m], ``> 0``.
        spacing: maximum distance between consecutive waypoints [m], ``> 0``.

    Returns:
        ``(M, 2)`` waypoints.
    """
    c = _as_points(corners, "corners")
    if c.shape[0] < 2:
        raise ValueError(f"corners: need at least 2 points, got {c.shape[0]}")
    if not radius > 0 or not spacing > 0:
        raise ValueError(f"radius and spacing must be > 0, got {radius}, {spacing}")
    pieces: list[FloatArray] = [c[:1]]
    cur = c[0]
    for k in range(1, c.shape[0]):
        v = c[k]
        if k == c.shape[0] - 1:
            pieces.append(_sample_line(cur, v, spacing))
            break
        w = c[k + 1]
        d_in = v - c[k - 1]
        d_out = w - v
        l_in = float(np.hypot(*d_in))
        l_out = float(np.hypot(*d_out))
        if l_in == 0 or l_out == 0:
            raise ValueError(f"corners[{k}]: repeated point")
        e_in = d_in / l_in
        e_out = d_out / l_out
        turn = float(np.arctan2(e_in[0] * e_out[1] - e_in[1] * e_out[0], e_in @ e_out))
        if abs(turn) < 1e-9:
            continue
        tan_half = np.tan(abs(turn) / 2)
        r = min(radius, 0.5 * l_in / tan_half, 0.5 * l_out / tan_half)
        cut = r * tan_half
        t_start = v - e_in * cut
        t_end = v + e_out * cut
        pieces.append(_sample_line(cur, t_start, spacing))
        normal = np.array([-e_in[1], e_in[0]]) * np.sign(turn)
        centre = t_start + normal * r
        a0 = np.arctan2(t_start[1] - centre[1], t_start[0] - centre[0])
        n_arc = max(2, int(np.ceil(abs(turn) * r / spacing)))
        angles = a0 + np.linspace(0.0, turn, n_arc + 1)[1:]
        pieces.append(centre + r * np.stack([np.cos(angles), np.sin(angles)], axis=1))
        cur = t_end
    out = np.concatenate(pieces, axis=0)
    keep = np.concatenate([[True], np.hypot(*np.diff(out, axis=0).T) > 1e-9])
    return np.asarray(out[keep], dtype=np.float64)


def _sample_line(a: FloatArray, b: FloatArray, spacing: float) -> FloatArray:
    """Points after ``a`` up to and including ``b``, at most ``spacing`` apart."""
    length = float(np.hypot(*(b - a)))
    n = max(1, int(np.ceil(length / spacing)))
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    return np.asarray(a + s[:, None] * (b - a), dtype=np.float64)


# ------------------------------------------------------------ one env, compiled (vector env)
@numba.njit(cache=True, nogil=True)
def wall_distance_1(px: float, py: float, walls: FloatArray, n_walls: int) -> float:
    """Distance [m] of the point ``(px, py)`` to the nearest of the first ``n_walls`` walls of
    ``walls (W, 4)`` (``inf`` without walls): one env's :func:`min_wall_distance` (the same
    arithmetic, so the same result bit for bit)."""
    best = np.inf
    for w in range(n_walls):
        ax, ay = walls[w, 0], walls[w, 1]
        abx, aby = walls[w, 2] - ax, walls[w, 3] - ay
        apx, apy = px - ax, py - ay
        ab2 = abx**2 + aby**2
        t = (apx * abx + apy * aby) / (ab2 if ab2 > 0 else 1.0)
        t = min(max(t, 0.0), 1.0)
        cx, cy = ax + t * abx, ay + t * aby
        d = np.sqrt((px - cx) ** 2 + (py - cy) ** 2)
        if d < best:
            best = d
    return best


@numba.njit(cache=True, nogil=True)
def _meets(
    ax0: float, ay0: float, ax1: float, ay1: float, bx0: float, by0: float, bx1: float,
    by1: float,
) -> bool:
    """Closed intersection of segment a and segment b (:func:`segments_intersect`'s tests)."""
    rx, ry = ax1 - ax0, ay1 - ay0
    qx, qy = bx1 - bx0, by1 - by0
    o1 = rx * (by0 - ay0) - ry * (bx0 - ax0)
    o2 = rx * (by1 - ay0) - ry * (bx1 - ax0)
    o3 = qx * (ay0 - by0) - qy * (ax0 - bx0)
    o4 = qx * (ay1 - by0) - qy * (ax1 - bx0)
    if o1 * o2 > 0 or o3 * o4 > 0:
        return False
    if max(min(ax0, ax1), min(bx0, bx1)) > min(max(ax0, ax1), max(bx0, bx1)):
        return False
    return not max(min(ay0, ay1), min(by0, by1)) > min(max(ay0, ay1), max(by0, by1))


@numba.njit(cache=True, nogil=True)
def segment_meets_walls(
    x0: float, y0: float, x1: float, y1: float, walls: FloatArray, n_walls: int
) -> bool:
    """Whether the segment ``(x0, y0) -> (x1, y1)`` meets one of the first ``n_walls`` walls of
    ``walls (W, 4)`` (:func:`_meets`, closed): one env's path-crossing / occlusion test."""
    for w in range(n_walls):
        if _meets(x0, y0, x1, y1, walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]):
            return True
    return False
