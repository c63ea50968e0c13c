"""Round 17's probe: the greedy explorer driven at a fraction of the env's cruise speed.

Runs :class:`agents.greedy.GreedyExplorer` with ``cruise = c`` (``c = 1``: the explorer every
comparison uses) on random worlds, the env's defaults, on the diagnostic seeds 900000+ (used by
no evaluation and no training), and prints per ``c``: landmarks discovered, collisions, the
whole-episode RMS pose error and the RMS pose error over equal driving time against ``c = 1``
(per episode pair the first ``K`` steps, ``K`` the shorter episode; mean and median of the
pairs). It chose the base speed of round 17's run (0.85) before that run was trained
(``PREREG.txt``, 08:37 UTC)::

    .venv/bin/python docs/results/exploration/cruise_probe.py 1.0,0.8,0.85,0.9 80

The output of that command is ``cruise_probe.md``. About 40 s per 40 episodes and value of
``c`` with two workers.
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

SEED = 900_000


def _run(args: tuple[float, int, int]) -> tuple[float, list[tuple[int, bool, float, list[float]]]]:
    cruise, seed0, n = args
    import gymnasium as gym

    import grr_env  # noqa: F401
    from agents.evaluate import PolicySpec, run_episode
    from agents.greedy import GreedyExplorer

    def factory(env: Any, seed: int) -> GreedyExplorer:
        return GreedyExplorer.from_env(env, cruise=cruise)

    spec = PolicySpec(name=f"greedy, cruise {cruise}", factory=factory)
    env = gym.make("GRRSlam-v0", world="random")
    out = []
    for k in range(n):
        e = run_episode(env, spec, seed0 + k)
        out.append((e.landmarks, e.collided, e.pose_rms, list(e.pose_errors)))
    return cruise, out


def _rms(e: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def main() -> None:
    scales = [float(x) for x in sys.argv[1].split(",")] if len(sys.argv) > 1 else [1.0, 0.85]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    if 1.0 not in scales:
        scales = [1.0, *scales]
    half = n // 2
    jobs = [(c, SEED + h * half, half) for c in scales for h in range(2)]
    res: dict[float, list[tuple[int, bool, float, list[float]]]] = {}
    with ProcessPoolExecutor(2) as ex:
        for c, out in ex.map(_run, jobs):
            res.setdefault(c, []).extend(out)
    base = res[1.0]
    print(f"greedy explorer at cruise c, random worlds, seeds {SEED}-{SEED + 2 * half - 1}\n")
    print("| c | landmarks | collisions | RMS pose error [m] | equal time − c=1: mean | median |")
    print("|---|---|---|---|---|---|")
    for c in scales:
        r = res[c]
        et = []
        for a, b in zip(r, base, strict=True):
            k = min(len(a[3]), len(b[3]))
            et.append(_rms(a[3][:k]) - _rms(b[3][:k]))
        print(f"| {c} | {np.mean([x[0] for x in r]):.1f} | {sum(x[1] for x in r)}/{len(r)} | "
              f"{np.mean([x[2] for x in r]):.3f} | {np.mean(et):+.4f} | {np.median(et):+.4f} |")


if __name__ == "__main__":
    main()
