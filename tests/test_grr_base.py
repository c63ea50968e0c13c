"""GRR's base scheme (``GrrResampler(base=...)``) and its per-group conditions."""

from __future__ import annotations

import numpy as np
import pytest

from filters.grr import GROUP_STATUS, GrrResampler
from filters.kdtree import kd_cells
from filters.registry import get_resampler
from filters.resampling import CLASSIC_SCHEMES, copy_counts

N = 50
_CENTRES = np.array([[-10.0, -10.0], [-10.0, 10.0], [10.0, -10.0], [10.0, 10.0]])
_SIZES = (13, 12, 13, 12)  # the depth-2 KD cells of 50 particles


def _four_clusters(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    label = np.repeat(np.arange(4), _SIZES)[rng.permutation(N)]
    xy = _CENTRES[label] + rng.normal(0.0, 0.5, (N, 2))
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, N)]), label


def _uneven_weights(seed: int) -> np.ndarray:
    """Log-normal weights so spread out that no depth-2 group is even."""
    w = np.exp(np.random.default_rng(seed).normal(0.0, 1.5, N))
    return w / w.sum()


@pytest.mark.parametrize("base", CLASSIC_SCHEMES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_qualifying_group_equals_the_base_bit_for_bit(base: str, seed: int) -> None:
    poses, _ = _four_clusters(seed)
    grr = GrrResampler(base=base)
    for w in (_uneven_weights(seed), np.full(N, 1.0 / N)):
        assert grr.select(w, poses).n_selected == 0
        rng_g, rng_b = np.random.default_rng(seed + 10), np.random.default_rng(seed + 10)
        got = grr.resample(w, rng_g, poses)
        want = get_resampler(base).resample(w, rng_b)
        np.testing.assert_array_equal(got.indices, want.indices)
        assert got.indices.dtype == want.indices.dtype
        assert rng_g.random() == rng_b.random()  # the generator advanced identically
        assert got.grr is not None and got.grr.reserved == 0


@pytest.mark.parametrize("base", CLASSIC_SCHEMES)
def test_reserved_slots_plus_the_base_scheme(base: str) -> None:
    """Group 0 (13 particles) qualifies: each gets one reserved copy and the base scheme draws
    the other 37 slots. The unbiased bases give mean copies (N - 13) w + 1 on a selected
    particle and (N - 13) w elsewhere (800 draws, 5 standard errors)."""
    poses, label = _four_clusters()
    raw = np.where(label == 0, 2.0, np.random.default_rng(3).uniform(0.2, 1.0, N))
    w = raw / raw.sum()
    grr = GrrResampler(base=base)
    sel = grr.select(w, poses)
    np.testing.assert_array_equal(sel.selected, label == 0)
    rng = np.random.default_rng(4)
    counts = np.array([copy_counts(grr.resample(w, rng, poses).indices, N) for _ in range(800)])
    assert (counts.sum(axis=1) == N).all()
    assert (counts[:, label == 0] >= 1).all()
    want = (N - 13) * w + (label == 0)
    se = np.sqrt((N - 13) * w * (1 - w) / counts.shape[0]) + 1e-3
    np.testing.assert_array_less(np.abs(counts.mean(axis=0) - want), 5 * se)
    if base in ("rsr", "systematic", "residual"):  # floor/ceil-type bases keep floor((N-13) w)
        assert (counts - (label == 0) >= np.floor((N - 13) * w - 1e-9)).all()


def test_base_through_the_registry_and_bad_names() -> None:
    assert get_resampler("grr", base="residual").base == "residual"
    assert GrrResampler().base == "rsr"
    with pytest.raises(ValueError, match="base: unknown scheme 'grr'; valid: rsr, systematic"):
        GrrResampler(base="grr")
    with pytest.raises(TypeError, match="base must be a scheme name"):
        GrrResampler(base=1)  # type: ignore[arg-type]


def test_group_conditions_known_answers() -> None:
    """Cell 0: all above the mean and even (qualifies); cell 1: even but one member below the
    mean; cell 2: above the mean but uneven; cell 3: below the mean and uneven."""
    poses, label = _four_clusters()
    raw = np.ones(N)
    raw[label == 0] = 3.0
    raw[label == 1] = 2.5
    raw[np.flatnonzero(label == 1)[0]] = 2.0
    m2 = np.flatnonzero(label == 2)
    raw[m2] = np.linspace(2.6, 4.5, m2.size)
    raw[label == 3] = np.linspace(0.1, 1.0, 12)
    w = raw / raw.sum()
    cond = GrrResampler().group_conditions(w, poses)
    np.testing.assert_array_equal(cond.ids, [0, 1, 2, 3])
    np.testing.assert_array_equal(cond.sizes, _SIZES)
    np.testing.assert_array_equal(cond.cells, kd_cells(poses, 2))
    np.testing.assert_array_equal(cond.all_above_mean, [True, False, True, False])
    np.testing.assert_array_equal(cond.even, [True, True, False, False])
    np.testing.assert_array_equal(cond.qualifying, [True, False, False, False])
    assert [GROUP_STATUS[s] for s in cond.status] == [
        "qualifying", "member not above the mean", "uneven", "member not above the mean",
    ]  # fmt: skip
    sel = GrrResampler().select(w, poses)
    np.testing.assert_array_equal(sel.qualifying_cells, cond.ids[cond.qualifying])


def test_group_conditions_small_cells_and_depth_beyond_the_leaves() -> None:
    """Depth 6 of 50 particles: every cell has at most one member, none is large enough."""
    poses, _ = _four_clusters()
    w = np.full(N, 1.0 / N)
    cond = GrrResampler(depth=6).group_conditions(w, poses)
    assert cond.ids.shape == (N,) and (cond.sizes == 1).all()
    assert not cond.large_enough.any() and (cond.status == 0).all()
    assert cond.even.all() and not cond.all_above_mean.any()  # uniform: even, never above


@pytest.mark.parametrize("base", CLASSIC_SCHEMES)
def test_compare_grr_base_option(base: str) -> None:
    from grr_env.cli import build_parser
    from grr_env.study.cli import build_config

    args = build_parser().parse_args(["compare", "--grr-base", base, "--runs", "2"])
    cfg = build_config(args)
    # rsr is GRR's default: no parameter, so the runs keep the default run keys
    assert cfg.params_for("grr") == ({} if base == "rsr" else {"base": base})
    assert get_resampler("grr", **cfg.params_for("grr")).base == base  # type: ignore[attr-defined]


def test_compare_grr_base_needs_grr_and_a_valid_name() -> None:
    from grr_env.cli import build_parser
    from grr_env.study.cli import build_config

    p = build_parser()
    with pytest.raises(ValueError, match="add grr to --resamplers"):
        build_config(p.parse_args(["compare", "--grr-base", "residual", "--resamplers", "rsr"]))
    with pytest.raises(ValueError, match="valid: rsr, systematic"):
        build_config(p.parse_args(["compare", "--grr-base", "nope"]))
