"""GRR's mechanism diagnostics (grr_env.study.diagnostics) on hand-built cases, and in a study."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from filters.grr import GrrResampler
from filters.resampling import rsr
from grr_env.study import diagnostics as dg

N = 50
_CENTRES = np.array([[-10.0, -10.0], [-10.0, 10.0], [10.0, -10.0], [10.0, 10.0]])
_SIZES = (13, 12, 13, 12)


def _four_clusters() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    label = np.repeat(np.arange(4), _SIZES)[rng.permutation(N)]
    xy = _CENTRES[label] + rng.normal(0.0, 0.5, (N, 2))
    return np.column_stack([xy, np.zeros(N)]), label


def test_rejection_ratio_known_answers() -> None:
    assert dg.rejection_ratio([0, 0, 1, 3], 4) == 0.25  # particle 2 has no copy
    assert dg.rejection_ratio([0, 0, 3, 3], 4) == 0.5
    assert dg.rejection_ratio(np.arange(7), 7) == 0.0
    assert dg.rejection_ratio([2, 2, 2], 3) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="indices in"):
        dg.rejection_ratio([0, 4], 4)


def test_weight_cv_known_answers() -> None:
    assert dg.weight_cv(np.full(8, 0.125)) == 0.0
    assert dg.weight_cv([3.0, 1.0]) == pytest.approx(0.5)  # w = .75, .25: std .25, mean .5
    # Nw = (0.5, 0.5, 2, 1): std sqrt(0.375); unnormalised input is normalised
    assert dg.weight_cv([1.0, 1.0, 4.0, 2.0]) == pytest.approx(np.sqrt(0.375))
    with pytest.raises(ValueError, match="non-negative"):
        dg.weight_cv([1.0, -1.0, 1.0])


def test_floor_ceil_bound_is_rsrs_expected_rejection_and_at_most_half_the_cv() -> None:
    """Nw = (0.5, 0.5, 2, 1): particles 0 and 1 each survive with probability 1/2 under RSR,
    so E[rejection] = 0.25 = mean (1 - Nw)_+; and for random weights the bound <= CV / 2 and
    RSR's mean rejection over 4000 draws matches it (4 standard errors)."""
    w = np.array([1.0, 1.0, 4.0, 2.0]) / 8.0
    assert dg.floor_ceil_rejection_bound(w) == pytest.approx(0.25)
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = rng.lognormal(0.0, rng.uniform(0.1, 1.5), N)
        v /= v.sum()
        assert dg.floor_ceil_rejection_bound(v) <= dg.weight_cv(v) / 2 + 1e-12
    v = rng.lognormal(0.0, 0.6, N)
    v /= v.sum()
    rej = np.array([dg.rejection_ratio(rsr(v, rng), N) for _ in range(4000)])
    se = rej.std() / np.sqrt(rej.size)
    assert abs(rej.mean() - dg.floor_ceil_rejection_bound(v)) < 4 * se + 1e-9


def test_spearman_known_answers_and_scipy() -> None:
    assert dg.spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert dg.spearman([1, 2, 3, 4], [4, 1e6, -1, -5]) == pytest.approx(-0.8)  # ranks 3 4 2 1
    assert np.isnan(dg.spearman([1, 1, 1], [1, 2, 3]))
    assert np.isnan(dg.spearman([1.0], [2.0]))
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=40), rng.integers(0, 5, 40).astype(float)  # with ties
    assert dg.spearman(x, y) == pytest.approx(stats.spearmanr(x, y).statistic, abs=1e-12)
    np.testing.assert_array_equal(dg.average_ranks(y), stats.rankdata(y))
    ties = np.array([3.0, 1.0, 3.0, 2.0])
    np.testing.assert_array_equal(dg.average_ranks(ties), [3.5, 1, 3.5, 2])


def test_weight_position_corr_heavier_nearer_is_minus_one() -> None:
    truth = np.array([1.0, 2.0, 0.3])
    poses = np.array([[1.0 + d, 2.0, 0.0] for d in (1.0, 2.0, 3.0, 4.0)])
    assert dg.weight_position_corr([0.4, 0.3, 0.2, 0.1], poses, truth) == pytest.approx(-1.0)
    assert dg.weight_position_corr([0.1, 0.2, 0.3, 0.4], poses, truth) == pytest.approx(1.0)
    assert np.isnan(dg.weight_position_corr(np.full(4, 0.25), poses, truth))


def test_group_shares_from_grrs_conditions() -> None:
    """Cell 0 qualifies; cell 1 is even with a member below the mean; cells 2, 3 are uneven
    and below the mean: above 1/4, even 2/4, qualifying 1/4."""
    poses, label = _four_clusters()
    raw = np.ones(N)
    raw[label == 0] = 5.0  # mean weight: 2.18 (raw units)
    raw[label == 1] = 2.5
    raw[np.flatnonzero(label == 1)[0]] = 2.0
    raw[label == 2] = np.linspace(0.2, 1.0, 13)
    raw[label == 3] = np.linspace(0.1, 1.0, 12)
    w = raw / raw.sum()
    shares = dg.group_shares(GrrResampler().group_conditions(w, poses))
    assert shares == (0.25, 0.5, 0.25)
    # a looser evenness makes cell 2 even too, not above the mean
    shares = dg.group_shares(GrrResampler(evenness=0.85).group_conditions(w, poses))
    assert shares == (0.25, 0.75, 0.25)


def _belief(w: np.ndarray, poses: np.ndarray, resampled: bool, anc: np.ndarray) -> object:
    return SimpleNamespace(
        pre_resample_weights=w, pre_resample_poses=poses, resampled=resampled, ancestors=anc
    )


def test_step_diagnostics_record() -> None:
    poses, label = _four_clusters()
    raw = np.where(label == 0, 3.0, 1.0)
    w = raw / raw.sum()
    rec = dg.StepDiagnostics(3, GrrResampler())
    anc = np.repeat(np.arange(25), 2)
    rec.record(0, _belief(w, poses, True, anc), np.array([-10.0, -10.0, 0.0]))
    rec.record(1, _belief(w, poses, False, np.arange(N)), np.array([-10.0, -10.0, 0.0]))
    a = rec.arrays()
    assert tuple(a) == dg.DIAGNOSTIC_KEYS
    assert a["rejection_ratio"][0] == 0.5 and np.isnan(a["rejection_ratio"][1])
    assert a["weight_cv"][0] == pytest.approx(dg.weight_cv(w)) and np.isnan(a["weight_cv"][1])
    # groups are evaluated whether or not the step resampled
    np.testing.assert_array_equal(a["groups_qualifying"][:2], [0.25, 0.25])
    np.testing.assert_array_equal(a["groups_even"][:2], [1.0, 1.0])
    assert a["weight_position_corr"][0] < -0.5  # the heavy cluster is where the truth is
    assert all(np.isnan(v[2]) for v in a.values())  # a step never recorded stays NaN


def test_study_records_and_summary_carry_the_diagnostics(tmp_path: object) -> None:
    """A short paper-world study: the per-step arrays are in every record, a GRR step has
    qualifying groups exactly when GRR selected particles (the same grouping), and the summary
    holds the seven metric names with the paper's figures."""
    from grr_env.study import StudyConfig, compare
    from grr_env.study.aggregate import Analysis

    cfg = StudyConfig(runs=2, max_steps=150, particles=20, sim={"sigma_r": 0.2})
    res = compare(cfg, str(tmp_path), analysis=Analysis(n_boot=200), workers=1, plots=False)
    for (_, r), recs in res.result.records.items():
        for rec in recs:
            for k in dg.DIAGNOSTIC_KEYS:
                assert rec[k].shape == (150,)
            assert np.isfinite(rec["weight_cv"]).all() and np.isfinite(rec["groups_even"]).all()
            if r == "grr":
                np.testing.assert_array_equal(rec["groups_qualifying"] > 0, rec["grr_selected"] > 0)
    names = {"rejection_ratio", "weight_cv", "groups_all_above_mean", "groups_even",
             "groups_qualifying", "weight_position_corr", "grr_selected"}  # fmt: skip
    rows = {(r.metric, r.resampler): r for r in res.rows if r.kind == "value"}
    assert names <= {m for m, _ in rows}
    assert rows[("rejection_ratio", "rsr")].paper == 0.2394
    assert rows[("weight_cv", "rsr")].paper == 0.2841
    assert rows[("grr_selected", "grr")].paper == 6.2
    assert np.isfinite(rows[("groups_qualifying", "rsr")].mean)
    md = res.summary_md.read_text()
    assert "## GRR's mechanism" in md and "0.2394 (RSR)" in md and "6.2000 (GRR)" in md


def test_fig5_frame_fills_its_canvas_and_colours_cells_by_the_failed_condition(
    tmp_path: object,
) -> None:
    import matplotlib.colors as mcolors
    from matplotlib.patches import Rectangle

    from grr_env.study.plots import STATUS_COLORS, frame_figure, grr_frame_figure

    poses, label = _four_clusters()
    poses[:, :2] = poses[:, :2] * [1.0, 0.05]  # a flat cloud: 20 m wide, 1 m high
    raw = np.ones(N)
    raw[label == 0] = 5.0
    raw[label == 1] = 2.5
    raw[np.flatnonzero(label == 1)[0]] = 2.0
    raw[label == 2] = np.linspace(0.2, 1.0, 13)
    w = raw / raw.sum()
    sel = GrrResampler().select(w, poses)
    rec = {
        "frame_poses": poses, "frame_weights": w, "frame_selected": sel.selected,
        "frame_cells": sel.cells, "frame_depth": np.asarray(2), "frame_step": np.asarray(7),
        "frame_true_pose": np.array([50.0, 0.0, 0.0]),  # far outside the cloud
    }  # fmt: skip
    fig = frame_figure(rec)
    fig.canvas.draw()
    ax = fig.axes[0]
    cax = ax.child_axes[0]
    box, cbox = ax.get_position(), cax.get_position()
    assert cbox.height == pytest.approx(box.height, rel=0.01)  # colorbar as tall as the axes
    tight = fig.get_tightbbox(fig.canvas.get_renderer())
    ext = ax.get_window_extent()
    assert ext.width * ext.height / (tight.width * tight.height * fig.dpi**2) > 0.45
    fills = [p for p in ax.patches if isinstance(p, Rectangle)]
    got = sorted(mcolors.to_hex(p.get_facecolor()[:3]) for p in fills)
    # cell 0 qualifies; 1 (a member at 2.0 < the mean 2.18), 2 and 3 have members below the mean
    want = sorted(mcolors.to_hex(STATUS_COLORS[k]) for k in (3, 1, 1, 1))
    assert got == want
    mean_line = next(ln for ln in ax.lines if ln.get_label() == "weighted mean")
    assert mean_line.get_zorder() > max(c.get_zorder() for c in ax.collections)
    path = tmp_path / "f.png"  # type: ignore[operator]
    assert grr_frame_figure(rec, path) == "f.png" and path.stat().st_size > 10_000
