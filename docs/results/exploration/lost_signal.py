"""Can a robot tell that its estimate is lost, and does driving back to old landmarks help?

    .venv/bin/python docs/results/exploration/lost_signal.py --episodes 40 \
        --out docs/results/exploration/lost_signal.md

Two probes on the diagnostic random-world seeds 900000+ (used by no training, validation or
evaluation run; the evaluation's env arguments, as ``crash_anatomy.py``):

1. **A lost signal.** The egocentric observation holds 16 ranges to the known walls from the
   *estimated* pose (``wall_ranges``) and the proximity ring's 16 ranges from the *true* pose
   (``proximity``, capped at 2 m), along the same angles from the heading. Their mean absolute
   difference (``wall_ranges`` capped at 2 m too; :func:`grr_env.observation.wall_mismatch`)
   is zero when the estimate is right. Over the
   shipped policy's steps, how well does it rank the steps by the true position error, against
   the filter's own position std (``pose_std``)? Spearman correlation, and the AUC for "error
   above 0.5 m".
2. **Relocalising on it.** The explorer's Relocalising option (:mod:`agents.greedy`; the
   ``greedy_relocalise`` base of :mod:`agents.residual`): when the difference exceeds 0.3 m,
   head for the mapped landmark with the cheapest route among those first mapped before the
   difference last was below 0.1 m (mapped while the estimate still held; beyond
   ``2 * revisit_radius``), by the explorer's own routes, once per lost spell. Run on the
   explorer alone and on the explorer with the wall reflex (:mod:`agents.reflex`), which
   survives lost spells. The thresholds (``agents.residual.RELOCALISE_THRESHOLDS``) were set
   once from the first probe's scale (a difference of 0.3 m flags a lost step with 97 %
   precision), not tuned on the outcome. (Round 14 first ran this probe with the same rule
   written out here; the shipped option reproduces its numbers.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))
import crash_anatomy as ca

from agents.evaluate import ENV_ID, model_policy
from agents.reflex import REFLEX_SCALE, WallReflex
from agents.residual import GreedyResidual
from grr_env import metrics
from grr_env.observation import wall_mismatch

LOST = 0.5  #: position error [m] of a lost step
RING_RANGE = 2.0  #: the proximity ring's range cap [m] (EgoParams.proximity_range)


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for ``label`` (Mann-Whitney)."""
    r = stats.rankdata(score)
    n1 = int(label.sum())
    n0 = label.size - n1
    return float((r[label].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def signal_probe(seeds: range) -> list[str]:
    spec = model_policy(ca.MODEL)
    env = gym.make(ENV_ID, **ca._env_kwargs())
    assert spec.wrapper is not None
    env = spec.wrapper(env)
    mm, err, std = [], [], []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        pol = spec.factory(env, s)
        done = False
        while not done:
            mm.append(wall_mismatch(obs, RING_RANGE))
            std.append(float(np.hypot(*np.asarray(obs["pose_std"], dtype=np.float64)[:2])))
            a, _ = pol.predict(obs, state=None, episode_start=None, deterministic=True)
            obs, _, term, trunc, info = env.step(a)
            done = bool(term or trunc)
            err.append(float(info["pose_error"]))
    m, e, sd = (np.asarray(x) for x in (mm, err, std))
    lost = e > LOST
    rows = [
        f"The shipped policy, {len(seeds)} episodes, {e.size} steps, {lost.mean():.3f} of them "
        f"with a position error above {LOST} m.",
        "",
        "| signal | Spearman with the error | AUC for error > 0.5 m |",
        "|---|---|---|",
        f"| wall-range difference (ring vs estimated pose) | {stats.spearmanr(m, e)[0]:.3f} | "
        f"{auc(m, lost):.3f} |",
        f"| filter's position std | {stats.spearmanr(sd, e)[0]:.3f} | {auc(sd, lost):.3f} |",
        "",
        "| difference above | share of steps | of those, lost | of the lost steps, flagged |",
        "|---|---|---|---|",
    ]
    for q in (0.1, 0.2, 0.3, 0.5):
        f = m > q
        rows.append(f"| {q} m | {f.mean():.3f} | {lost[f].mean():.3f} | {f[lost].mean():.3f} |")
    return rows


def drive(seeds: range, reflex: bool, relocalise: bool) -> dict[str, float]:
    """The explorer (residual 0) or the explorer with the wall reflex, with or without the
    shipped relocalisation (``GreedyResidual(relocalise=True)``), over ``seeds``."""
    env = GreedyResidual(
        gym.make(ENV_ID, **ca._env_kwargs()),
        scale=REFLEX_SCALE if reflex else 0.5,
        relocalise=relocalise,
    )
    rfx = WallReflex.from_env(env) if reflex else None
    per_ep = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        err: list[float] = []
        done = term = False
        info: dict[str, Any] = {}
        while not done:
            a = rfx.predict(obs)[0] if rfx is not None else np.zeros(2, dtype=np.float32)
            obs, _, term, trunc, info = env.step(a)
            done = bool(term or trunc)
            err.append(float(info["pose_error"]))
        e = np.asarray(err)
        ex: Any = env._explorer
        per_ep.append(
            (
                metrics.run_rms(e),
                bool(term),
                int(info["n_seen"]),
                int(np.count_nonzero(e > LOST)),
                ex._states[0].relocalisations,
            )
        )
    v = np.asarray(per_ep, dtype=np.float64)
    return {
        "rms": metrics.table_rms(v[:, 0])[0],
        "crashes": v[:, 1].sum(),
        "landmarks": v[:, 2].mean(),
        "lost": v[:, 3].mean(),
        "spells": v[:, 4].mean(),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--signal-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=900000)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    seeds = range(args.seed, args.seed + args.episodes)
    lines = [
        "# A lost signal from the proximity ring, and relocalising on it",
        "",
        f"Seeds {seeds[0]}+ (diagnostic), random worlds, the evaluation's env arguments; "
        f"`python docs/results/exploration/lost_signal.py --episodes {args.episodes}`.",
        "",
        "## 1. How well the ring tells a lost estimate",
        "",
        *signal_probe(range(args.seed, args.seed + args.signal_episodes)),
        "",
        f"## 2. Relocalising on it ({args.episodes} episodes per driver)",
        "",
        "| driver | RMS pose error [m] | crashes | landmarks | steps with error > 0.5 m, "
        "mean | relocalisations per episode |",
        "|---|---|---|---|---|---|",
    ]
    for name, reflex, reloc in (
        ("greedy explorer", False, False),
        ("greedy + relocalise", False, True),
        ("greedy + wall reflex", True, False),
        ("greedy + wall reflex + relocalise", True, True),
    ):
        r = drive(seeds, reflex, reloc)
        lines.append(
            f"| {name} | {r['rms']:.3f} | {r['crashes']:.0f} | {r['landmarks']:.1f} | "
            f"{r['lost']:.1f} | {r['spells']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
