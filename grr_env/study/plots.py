"""Figures of a study (matplotlib, Agg backend, PNG).

* ``pose_error.png`` / ``feature_error.png`` — the paper's Figs. 6–7: per-step mean over runs of
  the pose (feature) error with a ± one std band over runs, per resampler.
* ``nees.png`` — pose NEES averaged over runs against the χ² 95% band for that many runs.
* ``diversity.png`` — ESS before resampling, distinct particles after it and unique ancestors
  ``k`` steps back, mean over runs.
* ``paired_rms.png`` — per-run RMS pose and feature error, treatment against baseline, one dot
  per seed (points below the diagonal: the treatment did better on that seed).
* ``grr_frame.png`` — the paper's Fig. 5: one step's particle cloud with the KD cells at GRR's
  depth, each filled by the GRR condition it fails, the selected particles circled, the
  weighted mean and the true pose.

With several filters the names get a ``_<filter>`` suffix.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import offset_copy

from grr_env import metrics
from grr_env.study.aggregate import Analysis, stack, time_axis
from grr_env.study.config import StudyConfig
from grr_env.study.store import Record

COLORS: dict[str, str] = {
    "rsr": "tab:red",
    "grr": "tab:blue",
    "systematic": "tab:green",
    "stratified": "tab:orange",
    "multinomial": "tab:purple",
    "residual": "tab:brown",
}


def _color(name: str, i: int) -> str:
    return COLORS.get(name, f"C{i % 10}")


def _order(config: StudyConfig) -> list[str]:
    return [config.baseline] + [r for r in config.resamplers if r != config.baseline]


def _save(fig: Any, path: Path, **kw: Any) -> str:
    """Write ``fig`` to ``path`` atomically (a temporary beside it, then a rename: a study
    killed while drawing never leaves a truncated figure) and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png", **kw)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        plt.close(fig)
    return path.name


def _smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` steps (NaN-aware), for jagged per-step series."""
    if width <= 1:
        return x
    ok = np.isfinite(x)
    kernel = np.ones(width)
    num = np.convolve(np.where(ok, x, 0.0), kernel, mode="same")
    den = np.convolve(ok.astype(np.float64), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def _band_plot(
    ax: Any,
    t: np.ndarray,
    data: np.ndarray,
    label: str,
    color: str,
    band: bool = True,
    smooth: int = 1,
) -> None:
    mean, std = metrics.across_runs(data)
    mean, std = _smooth(mean, smooth), _smooth(std, smooth)
    n = t.shape[0]
    ax.plot(t[:n], mean[:n], color=color, lw=1.3, label=label)
    if band:
        ax.fill_between(t[:n], (mean - std)[:n], (mean + std)[:n], color=color, alpha=0.2, lw=0)


def error_over_time(
    config: StudyConfig,
    records: dict[tuple[str, str], list[Record]],
    filt: str,
    key: str,
    ylabel: str,
    title: str,
    path: Path,
) -> str:
    """Figs. 6–7: mean ± std over runs of a per-step error."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, res in enumerate(_order(config)):
        recs = records[(filt, res)]
        t = time_axis(recs)
        data = stack(recs, key)
        rms = float(np.nanmean([metrics.run_rms(np.asarray(r[key])) for r in recs]))
        label = f"{res.upper()} (mean ± std over {len(recs)} runs; per-run RMS {rms:.3f} m)"
        _band_plot(ax, t, data, label, _color(res, i))
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def nees_figure(
    config: StudyConfig, records: dict[tuple[str, str], list[Record]], filt: str, path: Path
) -> str:
    """Run-averaged pose NEES against the χ² 95% band."""
    fig, ax = plt.subplots(figsize=(8, 4))
    m_max = 0
    t_all = None
    for i, res in enumerate(_order(config)):
        recs = records[(filt, res)]
        t = time_axis(recs)
        avg, counts = metrics.average_nees(stack(recs, "nees"))
        m_max = max(m_max, int(counts.max()) if counts.size else 0)
        t_all = t if t_all is None or t.shape[0] > t_all.shape[0] else t_all
        ax.plot(t[: avg.shape[0]], avg, color=_color(res, i), lw=1.0, label=res.upper())
    if m_max and t_all is not None:
        lo, hi = metrics.nees_band(m_max)
        label = f"χ² 95% band, M={m_max} [{lo:.2f}, {hi:.2f}]"
        ax.axhspan(lo, hi, color="0.5", alpha=0.3, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mean pose NEES (3 DOF)")
    ax.set_title(f"Consistency: pose NEES averaged over runs ({filt})")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def diversity_figure(
    config: StudyConfig,
    records: dict[tuple[str, str], list[Record]],
    filt: str,
    analysis: Analysis,
    path: Path,
) -> str:
    """ESS, distinct particles and unique ancestors k steps back, mean over runs."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    t0 = time_axis(records[(filt, config.baseline)])
    dt = float(np.median(np.diff(t0))) if t0.shape[0] > 1 else 1.0
    smooth = max(1, round(1.0 / dt))  # a 1 s moving average
    for i, res in enumerate(_order(config)):
        recs = records[(filt, res)]
        t = time_axis(recs)
        c = _color(res, i)
        _band_plot(axes[0], t, stack(recs, "ess"), res.upper(), c, smooth=smooth)
        _band_plot(axes[1], t, stack(recs, "distinct"), res.upper(), c, smooth=smooth)
        uniq = np.full((len(recs), t.shape[0]), np.nan)
        for j, r in enumerate(recs):
            u = metrics.unique_ancestors(np.asarray(r["ancestors"]), analysis.ancestry_k)
            uniq[j, : u.shape[0]] = u
        _band_plot(axes[2], t, uniq, res.upper(), c)
    axes[0].set_ylabel(f"ESS before resampling\n({smooth}-step mean)")
    axes[1].set_ylabel(f"distinct after resampling\n({smooth}-step mean)")
    axes[2].set_ylabel(f"unique ancestors\n{analysis.ancestry_k} steps back")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_title(f"Particle diversity, mean ± std over runs ({filt}, N={config.particles})")
    fig.tight_layout()
    return _save(fig, path)


def paired_figure(
    config: StudyConfig, records: dict[tuple[str, str], list[Record]], filt: str, path: Path
) -> str:
    """Per-seed RMS errors, each other resampler against the baseline."""
    base = config.baseline
    others = [r for r in config.resamplers if r != base]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.3))

    def rms(res: str, key: str) -> np.ndarray:
        return np.array([metrics.run_rms(np.asarray(r[key])) for r in records[(filt, res)]])

    for i, res in enumerate(others):
        for ax, key, name in zip(
            axes, ("pose_error", "feature_rms"), ("pose", "feature"), strict=True
        ):
            ax.scatter(rms(base, key), rms(res, key), s=14, color=_color(res, i + 1),
                       label=res.upper())  # fmt: skip
            ax.set_title(f"per-run RMS {name} error [m]")
    for ax in axes:
        lim = [0.0, max(1e-9, *[float(np.nanmax(c.get_offsets())) for c in ax.collections])]
        ax.plot(lim, lim, color="0.4", lw=0.8, ls="--")
        ax.set_xlabel(f"{base.upper()}")
        ax.set_ylabel("other resampler")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Paired runs (same trace per seed), {filt}")
    fig.tight_layout()
    return _save(fig, path)


#: Fill colours of the KD cells in the Fig. 5 frame, by :data:`filters.grr.GROUP_STATUS` code.
STATUS_COLORS: tuple[str, ...] = ("0.75", "tab:red", "tab:orange", "tab:green")
STATUS_LABELS: tuple[str, ...] = (
    "too small (< min_group_size)",
    "a member not above the mean weight",
    "uneven ((max − min)/max ≥ evenness)",
    "qualifying (selected)",
)


def _fit_aspect(
    x0: float, x1: float, y0: float, y1: float, lo: float = 0.45, hi: float = 1.6
) -> tuple[float, float, float, float]:
    """Widen the shorter side of ``[x0, x1] x [y0, y1]`` so its height/width lies in
    ``[lo, hi]`` (a frame neither a strip nor a column), keeping the centre."""
    w, h = x1 - x0, y1 - y0
    if h < lo * w:
        c, h = 0.5 * (y0 + y1), lo * w
        y0, y1 = c - h / 2, c + h / 2
    elif h > hi * w:
        c, w = 0.5 * (x0 + x1), h / hi
        x0, x1 = c - w / 2, c + w / 2
    return x0, x1, y0, y1


def grr_frame_figure(
    record: Record, path: Path, title: str = "", grouping: Any | None = None
) -> str | None:
    """Draw :func:`frame_figure` into ``path`` (PNG, trimmed to its content); ``None`` when the
    record holds no GRR frame."""
    fig = frame_figure(record, title, grouping)
    if fig is None:
        return None
    return _save(fig, path, bbox_inches="tight", pad_inches=0.08)


def frame_figure(record: Record, title: str = "", grouping: Any | None = None) -> Any | None:
    """Fig. 5: one step's particles (colour: weight) in the KD cells at GRR's depth, each cell
    filled by the first GRR condition it fails (:attr:`filters.grr.GroupConditions.status`), the
    selected particles circled, the weighted mean on top and the true pose (an arrow with its
    distance when it lies outside the cloud's frame).

    ``grouping``: the :class:`filters.grr.GrrResampler` whose conditions colour the cells (the
    study's GRR; default: the paper's at the record's depth).
    """
    from filters.grr import GrrResampler
    from filters.kdtree import kd_partition

    if "frame_poses" not in record or int(np.asarray(record["frame_depth"])) < 0:
        return None
    poses = np.asarray(record["frame_poses"], dtype=np.float64)
    w = np.asarray(record["frame_weights"], dtype=np.float64)
    sel = np.asarray(record["frame_selected"], dtype=bool)
    depth = int(np.asarray(record["frame_depth"]))
    truth = np.asarray(record["frame_true_pose"], dtype=np.float64)
    grr = grouping if grouping is not None else GrrResampler(depth=depth)
    if grr.depth_for(w.shape[0]) != depth:
        grr = dataclasses.replace(grr, depth=depth)
    cond = grr.group_conditions(w, poses)
    lo, hi = poses[:, :2].min(axis=0), poses[:, :2].max(axis=0)
    pad = np.maximum(0.06 * (hi - lo), 0.01)
    x0, x1, y0, y1 = _fit_aspect(lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1])
    part = kd_partition(poses, depth, bounds=(x0, x1, y0, y1))
    ax_w = 6.0
    ax_h = ax_w * (y1 - y0) / (x1 - x0)
    fig = plt.figure(figsize=(ax_w + 1.6, ax_h + 2.1))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    status = cond.status
    for cid, st in zip(cond.ids, status, strict=True):
        rect = part.rects[cid]
        if np.all(np.isfinite(rect)):
            ax.add_patch(
                Rectangle(
                    (rect[0], rect[2]), rect[1] - rect[0], rect[3] - rect[2],
                    fc=STATUS_COLORS[st], alpha=0.22, ec="0.45", lw=0.6, zorder=1,
                )
            )  # fmt: skip
    for seg, d in zip(part.segments, part.segment_depth, strict=True):
        ax.plot(seg[:, 0], seg[:, 1], color="0.25", lw=max(0.6, 1.6 - 0.3 * d), zorder=2)
    sizes = 10 + 60 * w / max(float(w.max()), 1e-300)
    sc = ax.scatter(poses[:, 0], poses[:, 1], s=sizes, c=w, cmap="viridis", zorder=3,
                    edgecolors="k", linewidths=0.3)  # fmt: skip
    handles: list[Any] = [
        Patch(fc=STATUS_COLORS[k], alpha=0.5, ec="0.45",
              label=f"{STATUS_LABELS[k]}: {int(np.count_nonzero(status == k))} cell(s)")
        for k in range(len(STATUS_LABELS))
    ]  # fmt: skip
    handles.append(
        ax.scatter(
            poses[sel, 0], poses[sel, 1], s=sizes[sel] + 90, facecolors="none",
            edgecolors="tab:red", lw=1.4, zorder=4, label=f"GRR-selected ({int(sel.sum())})",
        )
    )  # fmt: skip
    mean = w @ poses[:, :2]
    (mline,) = ax.plot(mean[0], mean[1], marker="X", ms=13, mfc="tab:orange", mec="white",
                       mew=1.5, ls="none", zorder=10, label="weighted mean")  # fmt: skip
    handles.append(mline)
    inside = x0 <= truth[0] <= x1 and y0 <= truth[1] <= y1
    dist = float(np.hypot(*(truth[:2] - mean)))
    if inside:
        (tline,) = ax.plot(truth[0], truth[1], marker="*", ms=17, color="k", mec="white",
                           ls="none", zorder=11, label="true pose")  # fmt: skip
    else:  # an arrow from the weighted mean towards the truth, to the frame's edge
        d = (truth[:2] - mean) / max(dist, 1e-300)
        span = 0.42 * min(x1 - x0, y1 - y0)
        tip = mean + d * span
        ax.annotate(
            "", xy=tuple(tip), xytext=tuple(mean), zorder=9,
            arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.4},
        )  # fmt: skip
        (tline,) = ax.plot([], [], marker=r"$\rightarrow$", ms=14, color="k", ls="none",
                           label=f"towards the true pose ({dist:.3f} m from the mean)")  # fmt: skip
    handles.append(tline)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    cax = ax.inset_axes((1.02, 0.0, 0.035, 1.0))  # axes coordinates: exactly the axes' height
    fig.colorbar(sc, cax=cax, label="weight")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    step = int(np.asarray(record["frame_step"]))
    ax.set_title(
        title or f"GRR, step {step}: KD cells (depth {depth}) by the condition they fail",
        fontsize=10,
    )
    below = offset_copy(ax.transAxes, fig, y=-30, units="points")  # under the x label
    ax.legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.0),
              bbox_transform=below, ncol=2, frameon=False)  # fmt: skip
    return fig


def study_figures(
    config: StudyConfig,
    records: dict[tuple[str, str], list[Record]],
    out_dir: str | Path,
    analysis: Analysis | None = None,
) -> list[str]:
    """Draw every figure of a study into ``out_dir``; returns the file names."""
    a = analysis or Analysis()
    out = Path(out_dir)
    names: list[str] = []
    multi = len(config.filters) > 1
    for filt in config.filters:
        sfx = f"_{filt}" if multi else ""
        names.append(
            error_over_time(
                config, records, filt, "pose_error", "pose error [m]",
                f"Pose error over time ({filt}; cf. paper Fig. 6)", out / f"pose_error{sfx}.png",
            )
        )  # fmt: skip
        names.append(
            error_over_time(
                config, records, filt, "feature_rms", "RMS feature error [m]",
                f"Feature error over time ({filt}; cf. paper Fig. 7)",
                out / f"feature_error{sfx}.png",
            )
        )  # fmt: skip
        names.append(nees_figure(config, records, filt, out / f"nees{sfx}.png"))
        names.append(diversity_figure(config, records, filt, a, out / f"diversity{sfx}.png"))
        if len(config.resamplers) > 1:
            names.append(paired_figure(config, records, filt, out / f"paired_rms{sfx}.png"))
        if "grr" in config.resamplers and config.frame_run < config.runs:
            rec = records[(filt, "grr")][config.frame_run]
            from grr_env.study.diagnostics import grouping_for

            name = grr_frame_figure(rec, out / f"grr_frame{sfx}.png", grouping=grouping_for(config))
            if name:
                names.append(name)
    return names


def sweep_figure(
    panels: Sequence[tuple[str, Sequence[str], Sequence[str], np.ndarray, np.ndarray]],
    path: Path,
    metric_label: str,
) -> str:
    """Heat maps of the relative change (treatment vs baseline) over sweep grids.

    ``panels``: ``(title, row labels, column labels, values (r, c), p-values (r, c))``; values are
    fractions (−0.1 = 10 % lower than the baseline).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), squeeze=False)
    finite = [np.abs(v[np.isfinite(v)]) for _, _, _, v, _ in panels]
    vmax = max([float(f.max()) for f in finite if f.size] + [0.05])
    for ax, (title, rows, cols, vals, ps) in zip(axes[0], panels, strict=True):
        im = ax.imshow(vals * 100, cmap="RdBu_r", vmin=-vmax * 100, vmax=vmax * 100)
        ax.set_xticks(range(len(cols)), cols, fontsize=8)
        ax.set_yticks(range(len(rows)), rows, fontsize=8)
        for (i, j), v in np.ndenumerate(vals):
            txt = "–" if not np.isfinite(v) else f"{v * 100:+.1f}%"
            p = ps[i, j]
            if np.isfinite(p):
                txt += f"\np={p:.2g}"
            ax.text(j, i, txt, ha="center", va="center", fontsize=8)
        ax.set_title(title, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.75, label=f"{metric_label} change [%]")
    fig.tight_layout()
    return _save(fig, path)
