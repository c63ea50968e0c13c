"""Speed of one resampling: RSR against GRR (median over repeated calls, one core).

    .venv/bin/python benchmarks/bench_resampling.py            # N = 50, 100, 1000
    .venv/bin/python benchmarks/bench_resampling.py --quick    # fewer repeats

Each case builds a fixed particle cloud (four Gaussian clusters, weights log-normal, the
particles of one depth-2 KD cell high and even so that GRR selects that group) and times
``scheme.resample(w, rng, poses)`` on prebuilt scheme objects — what a filter step pays — with
``perf_counter`` over batches of calls. Printed: the median and interquartile range per call
over the batches [us], GRR's overhead over RSR, and the KD grouping alone
(``filters.kdtree.kd_groups``).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from filters.grr import GrrResampler
from filters.kdtree import kd_cells, kd_groups
from filters.registry import get_resampler


def _cloud(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Four Gaussian clusters; the particles of KD cell 0 (depth 2) get high, even weights."""
    rng = np.random.default_rng(seed)
    centres = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]])
    label = rng.integers(0, 4, n)
    xy = centres[label] + rng.normal(0.0, 0.3, (n, 2))
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])
    logw = rng.normal(0.0, 0.5, n)
    high = kd_cells(poses, 2) == 0
    logw[high] = 1.5 + rng.normal(0.0, 0.03, int(high.sum()))
    w = np.exp(logw - logw.max())
    return w / w.sum(), poses


def _time(fn: Callable[[], object], batches: int, per_batch: int) -> tuple[float, float, float]:
    """Median and quartiles of the per-call time [us] over ``batches`` batches."""
    fn()  # warm up (caches, first-call imports)
    samples = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(per_batch):
            fn()
        samples.append((time.perf_counter() - t0) / per_batch * 1e6)
    q1, med, q3 = np.percentile(samples, [25, 50, 75])
    return float(med), float(q1), float(q3)


def _fmt(t: tuple[float, float, float]) -> str:
    return f"{t[0]:7.1f} [{t[1]:.0f}-{t[2]:.0f}]"


def _case(n: int, batches: int, per_batch: int) -> str:
    w, poses = _cloud(n)
    rng = np.random.default_rng(1)
    rsr = get_resampler("rsr")
    grr = GrrResampler()
    depth = grr.depth_for(n)
    r = _time(lambda: rsr.resample(w, rng), batches, per_batch)
    g = _time(lambda: grr.resample(w, rng, poses), batches, per_batch)
    k = _time(lambda: kd_groups(poses, depth), batches, per_batch)
    sel = grr.select(w, poses)
    return (
        f"{n:>6} {_fmt(r):>16} {_fmt(g):>16} {_fmt(k):>16} {g[0] - r[0]:>8.1f}us "
        f"{sel.n_selected:>5}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 1000])
    args = parser.parse_args()
    batches, per_batch = (15, 100) if args.quick else (50, 200)
    print(f"{'N':>6} {'rsr [us]':>16} {'grr [us]':>16} {'kd [us]':>16} {'overhead':>10} {'sel':>5}")
    for n in args.sizes:
        print(_case(n, batches, per_batch))


if __name__ == "__main__":
    main()
