"""What a residual policy changes in the explorer's action (issue 13).

    .venv/bin/python docs/results/exploration/residual_action.py --episodes 40 \
        --out docs/results/exploration/residual_action.md

Runs ``--model`` (default the policy shipped in rounds 6-17,
``docs/results/exploration/residual_prox_acc02``; deterministic actions) on random-world
episodes of its training distribution (``cfg.make_single_env()``: mirrored at random; no
baseline runs beside it, so nothing is paired) with seeds 900000+ (used by no training,
validation or evaluation run) and reports, per step, the residual's change of the explorer's
proposal (``info["applied_action"] - info["base_action"]``, in the env's action units: speed -1
= stopped, +1 = full speed (1 m/s), so 0.02 is 0.01 m/s; steering +-1 = +-30 degrees, so 0.1 is
3 degrees), overall and split by the proximity ring's nearest wall (the true distance the policy
reads, capped at 2 m). Shows whether the policy's larger pose error over equal driving time
could come from driving faster than the explorer (a faster robot gathers more drift per second)
or from steering elsewhere.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from agents.train import load_model


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=900000)
    p.add_argument("--model", default="docs/results/exploration/residual_prox_acc02")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    model, cfg = load_model(args.model)
    env = cfg.make_single_env()
    dv, ds, near, base_v, applied_v, ep_dv, crashed = [], [], [], [], [], [], []
    for seed in range(args.seed, args.seed + args.episodes):
        obs, _ = env.reset(seed=seed)
        done, e_dv = False, []
        term = False
        while not done:
            ring = float(np.min(obs["proximity"]))
            a, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc
            d = info["applied_action"] - info["base_action"]
            dv.append(d[0])
            ds.append(d[1])
            e_dv.append(d[0])
            near.append(ring < 1.0)
            base_v.append(info["base_action"][0])
            applied_v.append(info["applied_action"][0])
        ep_dv.append(float(np.mean(e_dv)))
        crashed.append(bool(term))
    dv_a, ds_a, near_a = np.asarray(dv), np.abs(np.asarray(ds)), np.asarray(near)
    lines = [
        "# The shipped residual policy's change of the explorer's action",
        "",
        f"{args.episodes} random-world episodes, seeds {args.seed}-{args.seed + args.episodes - 1}"
        f", {dv_a.size} steps, {sum(crashed)} crashes; `python "
        "docs/results/exploration/residual_action.py "
        f"--episodes {args.episodes}`. The env's action units: speed -1 = stopped, +1 = 1 m/s "
        "(a change of 0.02 is 0.01 m/s); steering +-1 = +-30 degrees (0.1 is 3 degrees).",
        "",
        "| | all steps | nearest wall < 1 m | nearest wall >= 1 m |",
        "|---|---|---|---|",
        f"| share of steps | 1 | {near_a.mean():.3f} | {1 - near_a.mean():.3f} |",
        f"| speed: applied - proposed, mean | {dv_a.mean():+.4f} | {dv_a[near_a].mean():+.4f} |"
        f" {dv_a[~near_a].mean():+.4f} |",
        f"| steering: abs(applied - proposed), mean | {ds_a.mean():.4f} | "
        f"{ds_a[near_a].mean():.4f} | {ds_a[~near_a].mean():.4f} |",
        f"| steering: share of steps changed by > 0.1 | {(ds_a > 0.1).mean():.3f} | "
        f"{(ds_a[near_a] > 0.1).mean():.3f} | {(ds_a[~near_a] > 0.1).mean():.3f} |",
        "",
        f"Mean speed: proposed {np.mean(base_v):.4f}, applied {np.mean(applied_v):.4f}. Per "
        f"episode, the mean speed change is positive in {sum(x > 0 for x in ep_dv)} of "
        f"{len(ep_dv)} episodes (range {min(ep_dv):+.4f} to {max(ep_dv):+.4f}).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
