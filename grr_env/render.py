"""Rendering of ``GRRSlam-v0``: a numpy rasteriser (``rgb_array``) and a window (``human``).

A frame has two panels (the paper's Figs. 4, 2 and 5 side by side):

* **map** (left, the whole world at one scale): walls (dark grey), true landmarks (grey ``x``),
  landmark estimates (blue dots) with their 95% covariance ellipses (``chi^2_2`` quantile 5.99),
  the landmarks observed this step (light green rays from the true pose), the true path and pose
  (green), the estimated path and pose (red; the pose as a dot with a heading tick), the particles
  (orange) and the square the zoom panel shows (thin grey).
* **zoom** (right, square, on the particle cloud, and the true pose when it is near; a teal
  line runs from the estimate toward the true pose):
  the particles as the resampler saw them this step (orange, darker for a larger weight), for GRR
  the KD cells at the group depth (grey rectangles) and the selected particles (magenta rings),
  the true pose (green) and the estimate (red), walls and landmarks nearby, and a scale bar.
  The whole panel turns pink on a step that collided. The line from the estimate toward the
  true pose is teal.
* **legend** (:data:`LEGEND`, bottom right of the zoom): one entry for every kind of mark.

Text (step, errors, ESS, GRR selection) is drawn with matplotlib's FreeType bindings; everything
else is numpy array indexing (no figure, no Python loop over particles or landmarks): a
816 x 480 frame costs 5-10 ms late in a lap (``benchmarks/bench_env.py`` reports the median).

``human`` mode shows the same frames in a matplotlib window (:class:`HumanWindow`). With no
interactive backend (a headless machine, ``MPLBACKEND=Agg``) it logs one message and shows
nothing; it never raises.

KD cells are drawn as the split lines of :func:`filters.kdtree.kd_partition` over the particles
the resampler saw, the zoom window being the root cell (so the cells tile the panel, Fig. 2).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from filters.belief import GrrSelection
from filters.kdtree import kd_partition

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Color = tuple[int, int, int]

_log = logging.getLogger(__name__)

#: The zoom panel includes the true pose when it is within this many particle-cloud sizes.
ZOOM_TRUTH_FACTOR: float = 3.0

#: 95% quantile of chi^2 with 2 degrees of freedom: the covariance ellipses' scale.
ELLIPSE_CHI2: float = 5.991464547107979

WHITE: Color = (255, 255, 255)
WALL: Color = (45, 45, 45)
TRUE_LM: Color = (150, 150, 150)
EST_LM: Color = (30, 90, 220)
ELLIPSE: Color = (120, 160, 240)
TRUE: Color = (0, 150, 0)
EST: Color = (215, 30, 30)
PARTICLE: Color = (255, 150, 30)
PARTICLE_DARK: Color = (170, 70, 0)
SELECTED: Color = (200, 0, 200)
CELL: Color = (130, 130, 130)
RAY: Color = (175, 225, 175)
FRAME: Color = (170, 170, 170)
TEXT: Color = (20, 20, 20)
COLLIDED: Color = (255, 225, 225)
ERROR: Color = (0, 165, 165)

#: The legend, drawn in the zoom panel: one entry per kind of mark in a frame (``(map)``:
#: drawn in the map panel only, ``(zoom)``: in the zoom panel only).
LEGEND: tuple[tuple[str, Color], ...] = (
    ("true path, pose", TRUE),
    ("estimated path, pose", EST),
    ("estimate to true pose", ERROR),
    ("particles", PARTICLE),
    ("particles, w > 1/N (zoom)", PARTICLE_DARK),
    ("GRR selected (zoom)", SELECTED),
    ("GRR KD cells (zoom)", CELL),
    ("landmark estimates", EST_LM),
    ("95% ellipses", ELLIPSE),
    ("true landmarks (x)", TRUE_LM),
    ("walls", WALL),
    ("observed now (map)", RAY),
    ("zoom window (map)", FRAME),
    ("collision this step", COLLIDED),
)


@dataclass(frozen=True)
class Scene:
    """What one frame shows (world coordinates: metres, radians).

    Attributes:
        true_pose: ``(3,)`` true robot pose.
        est_pose: ``(3,)`` the belief's mean pose.
        true_path: ``(T, 2)`` true positions so far.
        est_path: ``(T, 2)`` estimated positions so far.
        particles: ``(N, 3)`` particle poses after this step.
        seen_poses: ``(N, 3)`` particle poses the resampler saw this step.
        seen_weights: ``(N,)`` their normalised weights.
        landmark_means: ``(F, 2)`` landmark estimates (rows where ``seen`` is False are ignored).
        landmark_covs: ``(F, 2, 2)`` their covariances.
        seen: ``(F,)`` bool.
        true_landmarks: ``(F, 2)`` true landmark positions (NaN rows: none).
        observed: ``(k,)`` int ids of the landmarks observed this step.
        grr: GRR's selection this step, or ``None``.
        lines: text lines for the zoom panel's corner.
        collided: the robot hit a wall this step (the zoom panel turns pink).
    """

    true_pose: FloatArray
    est_pose: FloatArray
    true_path: FloatArray
    est_path: FloatArray
    particles: FloatArray
    seen_poses: FloatArray
    seen_weights: FloatArray
    landmark_means: FloatArray
    landmark_covs: FloatArray
    seen: NDArray[np.bool_]
    true_landmarks: FloatArray
    observed: IntArray
    grr: GrrSelection | None = None
    lines: tuple[str, ...] = ()
    collided: bool = False


@dataclass(frozen=True)
class _View:
    """Affine map from a world rectangle to a pixel rectangle (equal aspect, y up)."""

    px0: int  # panel left column
    py0: int  # panel top row
    pw: int  # panel width [px]
    ph: int  # panel height [px]
    wx0: float  # world x at the panel's left edge
    wy0: float  # world y at the panel's bottom edge
    scale: float  # pixels per metre

    @classmethod
    def fit(
        cls,
        px0: int,
        py0: int,
        pw: int,
        ph: int,
        xmin: float,
        xmax: float,
        ymin: float,
        ymax: float,
    ) -> _View:
        """The largest equal-aspect view of ``[xmin, xmax] x [ymin, ymax]``, centred."""
        scale = min(pw / max(xmax - xmin, 1e-12), ph / max(ymax - ymin, 1e-12))
        wx0 = 0.5 * (xmin + xmax) - 0.5 * pw / scale
        wy0 = 0.5 * (ymin + ymax) - 0.5 * ph / scale
        return cls(px0, py0, pw, ph, wx0, wy0, scale)

    def to_px(self, xy: FloatArray) -> FloatArray:
        """``(..., 2)`` world points -> ``(..., 2)`` pixel coordinates ``(col, row)`` (floats)."""
        out = np.empty(np.shape(xy), dtype=np.float64)
        out[..., 0] = self.px0 + (xy[..., 0] - self.wx0) * self.scale
        out[..., 1] = self.py0 + self.ph - 1 - (xy[..., 1] - self.wy0) * self.scale
        return out


@functools.lru_cache(maxsize=16)
def _disc_offsets(radius: float) -> IntArray:
    r = int(np.ceil(radius))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    keep = dx**2 + dy**2 <= radius**2 + 1e-9
    return np.stack([dx[keep], dy[keep]], axis=1).astype(np.intp)


@functools.lru_cache(maxsize=16)
def _ring_offsets(radius: float) -> IntArray:
    r = int(np.ceil(radius + 1))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    d = np.sqrt(dx**2 + dy**2)
    keep = np.abs(d - radius) <= 0.6
    return np.stack([dx[keep], dy[keep]], axis=1).astype(np.intp)


_CROSS = np.array([[0, 0], [1, 1], [-1, -1], [1, -1], [-1, 1], [2, 2], [-2, -2], [2, -2], [-2, 2]])
_SQUARE2 = np.array([[0, 0], [1, 0], [0, 1], [1, 1]])


class _Canvas:
    """An RGB image with vectorised primitives clipped to a view's panel."""

    def __init__(self, img: NDArray[np.uint8]) -> None:
        self.img = img

    def _put(self, view: _View, cols: IntArray, rows: IntArray, color: Color) -> None:
        ok = (
            (cols >= view.px0)
            & (cols < view.px0 + view.pw)
            & (rows >= view.py0)
            & (rows < view.py0 + view.ph)
        )
        self.img[rows[ok], cols[ok]] = color

    def stamp(self, view: _View, xy: FloatArray, offsets: IntArray, color: Color) -> None:
        """Draw the pixel pattern ``offsets (K, 2)`` at each world point ``xy (P, 2)``."""
        if xy.size == 0:
            return
        p = np.rint(view.to_px(np.asarray(xy, dtype=np.float64).reshape(-1, 2))).astype(np.intp)
        cols = (p[:, None, 0] + offsets[None, :, 0]).ravel()
        rows = (p[:, None, 1] + offsets[None, :, 1]).ravel()
        self._put(view, cols, rows, color)

    def segments(self, view: _View, seg: FloatArray, color: Color, thick: bool = False) -> None:
        """Draw world segments ``(S, 4)`` ``(x1, y1, x2, y2)``, clipped to the panel."""
        seg = np.asarray(seg, dtype=np.float64).reshape(-1, 4)
        if seg.shape[0] == 0:
            return
        a = view.to_px(seg[:, 0:2])
        b = view.to_px(seg[:, 2:4])
        ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
        a, b = a[ok], b[ok]
        lo = np.array([view.px0, view.py0], dtype=np.float64) - 0.5
        hi = np.array([view.px0 + view.pw, view.py0 + view.ph], dtype=np.float64) - 0.5
        a, b = _clip_segments(a, b, lo, hi)
        if a.shape[0] == 0:
            return
        d = b - a
        n = np.ceil(np.max(np.abs(d), axis=1)).astype(np.intp) + 1
        idx = np.repeat(np.arange(a.shape[0]), n)
        starts = np.cumsum(n) - n
        local = np.arange(idx.size) - np.repeat(starts, n)
        t = local / np.maximum(n[idx] - 1, 1)
        pts = np.rint(a[idx] + t[:, None] * d[idx]).astype(np.intp)
        if thick:
            cols = (pts[:, None, 0] + _SQUARE2[None, :, 0]).ravel()
            rows = (pts[:, None, 1] + _SQUARE2[None, :, 1]).ravel()
        else:
            cols, rows = pts[:, 0], pts[:, 1]
        self._put(view, cols, rows, color)

    def polyline(self, view: _View, xy: FloatArray, color: Color, thick: bool = False) -> None:
        """Draw the polyline through ``xy (T, 2)``."""
        if xy.shape[0] < 2:
            return
        self.segments(view, np.concatenate([xy[:-1], xy[1:]], axis=1), color, thick)

    def rects(self, view: _View, rects: FloatArray, color: Color) -> None:
        """Outline world rectangles ``(R, 4)`` ``(xmin, ymin, xmax, ymax)``."""
        r = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
        x0, y0, x1, y1 = r.T
        seg = np.concatenate(
            [
                np.stack([x0, y0, x1, y0], axis=1),
                np.stack([x1, y0, x1, y1], axis=1),
                np.stack([x1, y1, x0, y1], axis=1),
                np.stack([x0, y1, x0, y0], axis=1),
            ]
        )
        self.segments(view, seg, color)

    def fill(self, view: _View, color: Color) -> None:
        """Fill the view's panel."""
        self.img[view.py0 : view.py0 + view.ph, view.px0 : view.px0 + view.pw] = color

    def text(self, col: int, row: int, s: str, color: Color = TEXT) -> int:
        """Blend the string ``s`` with its top-left at pixel ``(col, row)``; returns its height."""
        alpha = _text_bitmap(s)
        if alpha.size == 0:
            return 0
        full_h = int(alpha.shape[0])
        # Crop the bitmap to the canvas on every side (a small frame may place text off it).
        if row < 0 or col < 0:
            alpha = alpha[max(0, -row) :, max(0, -col) :]
            row, col = max(row, 0), max(col, 0)
        h, w = alpha.shape
        H, W = self.img.shape[:2]
        h = min(h, H - row)
        w = min(w, W - col)
        if h <= 0 or w <= 0:
            return 0
        a = alpha[:h, :w, None].astype(np.float32) / 255.0
        region = self.img[row : row + h, col : col + w].astype(np.float32)
        blended = region * (1.0 - a) + np.asarray(color, dtype=np.float32) * a
        self.img[row : row + h, col : col + w] = np.rint(blended).astype(np.uint8)
        return full_h


def _clip_segments(
    a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Liang–Barsky clipping of segments ``a -> b`` ``(S, 2)`` to the box ``[lo, hi]``."""
    inside = (a >= lo) & (a <= hi) & (b >= lo) & (b <= hi)
    if inside.all():
        return a, b
    d = b - a
    p = np.concatenate([-d, d], axis=1)  # (S, 4): constraints p * t <= q
    q = np.concatenate([a - lo, hi - a], axis=1)
    parallel = p == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = q / np.where(parallel, 1.0, p)
    t0 = np.max(np.where(p < 0, r, 0.0), axis=1)
    t1 = np.min(np.where(p > 0, r, 1.0), axis=1)
    keep = ~np.any(parallel & (q < 0), axis=1) & (t0 <= t1)
    t0, t1, a, d = t0[keep, None], t1[keep, None], a[keep], d[keep]
    return a + t0 * d, a + t1 * d


@functools.lru_cache(maxsize=1)
def _font() -> Any:
    from matplotlib import font_manager, ft2font

    font = ft2font.FT2Font(font_manager.findfont("DejaVu Sans"))
    font.set_size(9, 72)
    return font


@functools.lru_cache(maxsize=256)
def _text_bitmap(s: str) -> NDArray[np.uint8]:
    """The alpha bitmap ``(h, w)`` uint8 of ``s`` (cached: legends and labels repeat)."""
    if not s:
        return np.zeros((0, 0), dtype=np.uint8)
    font = _font()
    font.set_text(s, 0.0)
    font.draw_glyphs_to_bitmap(antialiased=True)
    out = np.array(font.get_image(), dtype=np.uint8)
    out.setflags(write=False)
    return out


def ellipse_polylines(
    means: FloatArray, covs: FloatArray, chi2: float = ELLIPSE_CHI2, n: int = 24
) -> FloatArray:
    """Outline points ``(F, n + 1, 2)`` of the ellipses ``x^T P^-1 x = chi2`` around ``means``.

    ``covs (F, 2, 2)`` are symmetric PSD; eigen-decomposed in closed form (no loop).
    """
    a = covs[:, 0, 0]
    b = 0.5 * (covs[:, 0, 1] + covs[:, 1, 0])
    c = covs[:, 1, 1]
    tr = 0.5 * (a + c)
    disc = np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b**2, 0.0))
    l1 = np.maximum(tr + disc, 0.0)
    l2 = np.maximum(tr - disc, 0.0)
    angle = 0.5 * np.arctan2(2.0 * b, a - c)
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    ct, st = np.cos(t)[None, :], np.sin(t)[None, :]
    r1 = np.sqrt(chi2 * l1)[:, None]
    r2 = np.sqrt(chi2 * l2)[:, None]
    ca, sa = np.cos(angle)[:, None], np.sin(angle)[:, None]
    x = means[:, 0:1] + r1 * ct * ca - r2 * st * sa
    y = means[:, 1:2] + r1 * ct * sa + r2 * st * ca
    return np.stack([x, y], axis=-1)


def kd_split_segments(
    poses: FloatArray, depth: int, bounds: tuple[float, float, float, float]
) -> FloatArray:
    """``(S, 4)`` split lines ``(x1, y1, x2, y2)`` [m] of the KD tree over ``poses`` to ``depth``.

    ``bounds`` ``(xmin, xmax, ymin, ymax)`` is the root cell (it must contain every pose); the
    lines are :func:`filters.kdtree.kd_partition`'s, i.e. the very cells GRR grouped by.
    """
    part = kd_partition(poses[:, :2], depth, bounds=bounds)
    return np.asarray(part.segments.reshape(-1, 4), dtype=np.float64)


def _nice_length(target: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``target`` (> 0)."""
    p = 10.0 ** np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * p <= target:
            return float(m * p)
    return float(p)


def _fmt_length(m: float) -> str:
    if m >= 1.0:
        return f"{m:g} m"
    if m >= 0.01:
        return f"{m * 100:g} cm"
    return f"{m * 1000:g} mm"


class Renderer:
    """Draws :class:`Scene` s of one world into ``uint8 (H, W, 3)`` frames.

    Args:
        bounds: the world's ``(xmin, xmax, ymin, ymax)`` [m].
        walls: ``(W, 4)`` wall segments [m].
        height: frame height [px]; the width follows from the world's aspect (map panel) plus a
            square zoom panel, rounded up to a multiple of 16 (video codecs want that).
    """

    def __init__(
        self,
        bounds: tuple[float, float, float, float],
        walls: FloatArray,
        height: int = 480,
    ) -> None:
        if int(height) < 96:
            raise ValueError(f"render height must be >= 96 px, got {height}")
        self.height = int(height) + int(height) % 2
        xmin, xmax, ymin, ymax = (float(v) for v in bounds)
        margin = 0.02 * max(xmax - xmin, ymax - ymin)
        self._bounds = (xmin - margin, xmax + margin, ymin - margin, ymax + margin)
        aspect = (self._bounds[1] - self._bounds[0]) / (self._bounds[3] - self._bounds[2])
        map_w = int(np.clip(round(self.height * aspect), 48, 2 * self.height))
        zoom_w = self.height
        width = map_w + 4 + zoom_w
        self.width = int(-(-width // 16) * 16)
        self._map = _View.fit(0, 0, map_w, self.height, *self._bounds)
        self._zoom_px = (self.width - zoom_w, 0, zoom_w, self.height)
        self._walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        self._background: NDArray[np.uint8] | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of every frame."""
        return (self.height, self.width, 3)

    def _static(self, true_landmarks: FloatArray) -> NDArray[np.uint8]:
        if self._background is None:
            img = np.full(self.shape, 255, dtype=np.uint8)
            cv = _Canvas(img)
            x0 = self._zoom_px[0]
            img[:, self._map.pw : x0] = FRAME
            cv.segments(self._map, self._walls, WALL, thick=True)
            lm = true_landmarks[np.all(np.isfinite(true_landmarks), axis=1)]
            cv.stamp(self._map, lm, _CROSS, TRUE_LM)
            self._background = img
        return self._background

    def draw(self, scene: Scene) -> NDArray[np.uint8]:
        """The frame ``(H, W, 3)`` uint8 of ``scene``."""
        img = self._static(scene.true_landmarks).copy()
        cv = _Canvas(img)
        zoom = self._zoom_view(scene)
        self._draw_map(cv, scene, zoom)
        self._draw_zoom(cv, scene, zoom)
        return img

    # ------------------------------------------------------------------ panels
    def _zoom_view(self, scene: Scene) -> _View:
        """Square window on the particle cloud; the true pose joins it when it lies within
        ``ZOOM_TRUTH_FACTOR`` cloud sizes (else a green line from the estimate points to it)."""
        cloud = np.concatenate(
            [scene.seen_poses[:, :2], scene.particles[:, :2], scene.est_pose[None, :2]]
        )
        cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
        lo = cloud.min(axis=0)
        hi = cloud.max(axis=0)
        size = max(float(np.max(hi - lo)), 0.05)
        truth = scene.true_pose[:2]
        if np.all(np.isfinite(truth)) and (
            float(np.max(np.abs(truth - 0.5 * (lo + hi)))) <= ZOOM_TRUTH_FACTOR * size
        ):
            lo = np.minimum(lo, truth)
            hi = np.maximum(hi, truth)
        centre = 0.5 * (lo + hi)
        half = max(0.7 * float(np.max(hi - lo)), 0.05)
        x0, y0, w, h = self._zoom_px
        return _View.fit(
            x0, y0, w, h, centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half
        )

    def _draw_map(self, cv: _Canvas, s: Scene, zoom: _View) -> None:
        v = self._map
        if s.observed.size:
            tgt = s.true_landmarks[s.observed]
            tgt = tgt[np.all(np.isfinite(tgt), axis=1)]
            src = np.broadcast_to(s.true_pose[:2], tgt.shape)
            cv.segments(v, np.concatenate([src, tgt], axis=1), RAY)
        # zoom window outline
        zx1 = zoom.wx0 + zoom.pw / zoom.scale
        zy1 = zoom.wy0 + zoom.ph / zoom.scale
        cv.rects(v, np.array([[zoom.wx0, zoom.wy0, zx1, zy1]]), FRAME)
        self._draw_landmark_estimates(cv, v, s)
        cv.polyline(v, s.true_path, TRUE)
        cv.polyline(v, s.est_path, EST)
        cv.stamp(v, s.particles[:, :2], _disc_offsets(0.5), PARTICLE)
        self._draw_pose(cv, v, s.true_pose, TRUE, 8.0)
        self._draw_pose(cv, v, s.est_pose, EST, 8.0)

    def _draw_landmark_estimates(self, cv: _Canvas, v: _View, s: Scene) -> None:
        ok = s.seen & np.all(np.isfinite(s.landmark_means), axis=1)
        if not ok.any():
            return
        means = s.landmark_means[ok]
        covs = s.landmark_covs[ok]
        covs = np.where(np.isfinite(covs), covs, 0.0)
        outlines = ellipse_polylines(means, covs)
        seg = np.concatenate([outlines[:, :-1], outlines[:, 1:]], axis=2).reshape(-1, 4)
        cv.segments(v, seg, ELLIPSE)
        cv.stamp(v, means, _disc_offsets(1.5), EST_LM)

    def _draw_pose(
        self, cv: _Canvas, v: _View, pose: FloatArray, color: Color, tick: float
    ) -> None:
        if not np.all(np.isfinite(pose)):
            return
        length = tick / v.scale
        tip = pose[:2] + length * np.array([np.cos(pose[2]), np.sin(pose[2])])
        cv.segments(v, np.concatenate([pose[:2], tip])[None], color, thick=True)
        cv.stamp(v, pose[None, :2], _disc_offsets(3.0), color)

    def _draw_zoom(self, cv: _Canvas, s: Scene, v: _View) -> None:
        if s.collided:
            cv.fill(v, COLLIDED)
        cv.segments(v, self._walls, WALL, thick=True)
        lm = s.true_landmarks[np.all(np.isfinite(s.true_landmarks), axis=1)]
        cv.stamp(v, lm, _CROSS, TRUE_LM)
        self._draw_landmark_estimates(cv, v, s)
        cv.polyline(v, s.true_path, TRUE)
        cv.polyline(v, s.est_path, EST)
        if s.grr is not None and np.all(np.isfinite(s.seen_poses[:, :2])):
            zx1 = v.wx0 + v.pw / v.scale
            zy1 = v.wy0 + v.ph / v.scale
            cv.segments(
                v, kd_split_segments(s.seen_poses, s.grr.depth, (v.wx0, zx1, v.wy0, zy1)), CELL
            )
        w = s.seen_weights
        heavy = w > (1.0 / max(w.size, 1))
        cv.stamp(v, s.seen_poses[~heavy, :2], _disc_offsets(2.0), PARTICLE)
        cv.stamp(v, s.seen_poses[heavy, :2], _disc_offsets(2.0), PARTICLE_DARK)
        if s.grr is not None and s.grr.n_selected:
            cv.stamp(v, s.seen_poses[s.grr.selected, :2], _ring_offsets(5.0), SELECTED)
        if np.all(np.isfinite(s.true_pose)) and np.all(np.isfinite(s.est_pose)):
            # estimate -> truth (clipped at the panel edge when the truth lies outside)
            cv.segments(v, np.concatenate([s.est_pose[:2], s.true_pose[:2]])[None], ERROR)
        self._draw_pose(cv, v, s.true_pose, TRUE, 18.0)
        self._draw_pose(cv, v, s.est_pose, EST, 18.0)
        # scale bar, bottom left
        bar = _nice_length(0.25 * v.pw / v.scale)
        bar_px = bar * v.scale
        col0 = v.px0 + 10
        row = v.py0 + v.ph - 14
        cv.img[row : row + 2, col0 : col0 + round(bar_px)] = TEXT
        cv.text(col0, row - 14, _fmt_length(bar))
        # text, top left; legend, bottom right
        r = v.py0 + 4
        for line in s.lines:
            r += cv.text(v.px0 + 6, r, line) + 3
        self._draw_legend(cv, v)

    def _draw_legend(self, cv: _Canvas, v: _View) -> None:
        """:data:`LEGEND` in one or two columns on a white box, bottom right of ``v``'s panel
        (left of it stays free for the scale bar)."""
        line = 13
        col_w = 11 + max(_text_bitmap(label).shape[1] for label, _ in LEGEND) + 8
        n_cols = 2 if v.pw - 150 >= 2 * col_w else 1
        n_rows = -(-len(LEGEND) // n_cols)
        box_w, box_h = n_cols * col_w + 4, n_rows * line + 6
        c0 = v.px0 + v.pw - box_w - 4
        r0 = v.py0 + v.ph - box_h - 4
        cv.img[r0 : r0 + box_h, c0 : c0 + box_w] = WHITE
        cv.img[r0, c0 : c0 + box_w] = FRAME
        cv.img[r0 + box_h - 1, c0 : c0 + box_w] = FRAME
        cv.img[r0 : r0 + box_h, c0] = FRAME
        cv.img[r0 : r0 + box_h, c0 + box_w - 1] = FRAME
        for i, (label, color) in enumerate(LEGEND):
            c = c0 + 4 + (i // n_rows) * col_w
            r = r0 + 3 + (i % n_rows) * line
            cv.img[r + 2 : r + 9, c : c + 7] = TEXT  # a dark rim, so pale swatches show
            cv.img[r + 3 : r + 8, c + 1 : c + 6] = color
            cv.text(c + 11, r, label)


class HumanWindow:
    """A matplotlib window showing frames (``render_mode="human"``).

    Without an interactive matplotlib backend it logs once (``logging``, not a warning, so that
    checkers run with warnings as errors stay clean) and :meth:`show` does nothing.

    Args:
        fps: frames per second to pace the display at.
        title: window title.
    """

    def __init__(self, fps: float, title: str = "GRRSlam-v0") -> None:
        self.fps = float(fps)
        self.title = title
        self._fig: Any = None
        self._im: Any = None
        self._disabled = False

    @staticmethod
    def interactive_backend() -> bool:
        """Whether matplotlib's current backend can open a window."""
        import matplotlib

        backend = str(matplotlib.get_backend()).lower()
        from matplotlib.backends import BackendFilter, backend_registry

        return backend in set(backend_registry.list_builtin(BackendFilter.INTERACTIVE))

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Display ``frame (H, W, 3)``; a no-op when headless or after the window was closed."""
        if self._disabled:
            return
        import matplotlib.pyplot as plt

        if self._fig is None:
            if not self.interactive_backend():
                _log.info(
                    "render_mode='human': matplotlib backend %r is not interactive (headless?); "
                    "frames are not shown. Use render_mode='rgb_array' to get them.",
                    plt.get_backend(),
                )
                self._disabled = True
                return
            plt.ion()
            self._fig, ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
            self._fig.canvas.manager.set_window_title(self.title)
            ax.set_axis_off()
            self._fig.subplots_adjust(0, 0, 1, 1)
            self._im = ax.imshow(frame, interpolation="nearest")
        elif not plt.fignum_exists(self._fig.number):
            self._disabled = True
            return
        self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        """Close the window (idempotent)."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
            self._im = None


__all__ = [
    "ELLIPSE_CHI2",
    "HumanWindow",
    "Renderer",
    "Scene",
    "ellipse_polylines",
    "kd_split_segments",
]
