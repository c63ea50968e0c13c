"""Round 17's second rule (``PREREG.txt``, 09:17 UTC): the goals selection among the run's
checkpoints.

Scores the two checkpoints that were within every bound on the validation episodes (100k and
600k, ``validation.csv``) and greedy on the same 40 validation episodes (seeds 100,000+, the
run's training env arguments) with :mod:`agents.validation`'s goals rule: eligible when landmarks
>= greedy's, collisions <= greedy's and RMS pose error <= 1.25x greedy's; eligible ones ranked
by the mean paired equal-time pose error difference against greedy. It ran on the run directory
with its checkpoints (``/work/runs/r17/cruise085``, not in the repository; the selected 600k
checkpoint is ``model.zip`` here); its output is ``goals_selection.json``::

    .venv/bin/python docs/results/exploration/residual_cruise085/goals_selection.py RUN_DIR OUT
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

EPISODES, SEED = 40, 100_000
CANDIDATES = ("100000", "600000")


def _job(args: tuple[str, str]) -> tuple[str, Any]:
    import torch

    from agents.evaluate import baseline, baseline_env_kwargs, evaluate, model_policy
    from agents.train import read_run_config

    torch.set_num_threads(1)
    run, name = args
    if name == "greedy":
        cfg = read_run_config(f"{run}/model.zip")
        assert cfg is not None
        kw = baseline_env_kwargs(cfg.resolved_env_kwargs())
        return name, evaluate(baseline("greedy"), episodes=EPISODES, seed=SEED, env_kwargs=kw)
    spec = model_policy(f"{run}/checkpoints/model_{name}_steps.zip")
    return name, evaluate(spec, episodes=EPISODES, seed=SEED)


def main() -> None:
    from agents.evaluate import equal_time_pose_rms
    from agents.validation import POSE_RATIO_GOAL, GreedyReference

    run, out_path = sys.argv[1], sys.argv[2]
    with ProcessPoolExecutor(2) as ex:
        reps = dict(ex.map(_job, [(run, n) for n in ("greedy", *CANDIDATES)]))
    g = GreedyReference.of(reps["greedy"])
    out: dict[str, Any] = {
        "greedy": {"landmarks": g.landmarks, "collisions": g.collisions, "pose_rms": g.pose_rms}
    }
    for n in CANDIDATES:
        r = reps[n]
        ra, rb, _ = equal_time_pose_rms(r, g.report)
        lm = float(np.mean(r.values("landmarks")))
        col = int(np.sum(r.values("collided")))
        pose = float(np.nanmean(r.values("pose_rms")))
        ok = lm >= g.landmarks and col <= g.collisions and pose <= POSE_RATIO_GOAL * g.pose_rms
        out[n] = {"return": float(np.mean(r.values("ret"))), "landmarks": lm, "collisions": col,
                  "pose_rms": pose, "equal_time_vs_greedy": float(np.mean(ra - rb)),
                  "eligible": bool(ok)}  # fmt: skip
        print(n, out[n])
    with open(out_path, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
