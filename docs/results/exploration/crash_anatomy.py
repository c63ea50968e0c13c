"""What the policy shipped in rounds 6-17 and the greedy explorer do before they crash (issue 13).

    .venv/bin/python docs/results/exploration/crash_anatomy.py --episodes 40 \
        --out docs/results/exploration/crash_anatomy.md

Runs that policy (``docs/results/exploration/residual_prox_acc02``, deterministic actions) and
the greedy explorer on the same random-world episodes, seeds 900000+ (used by no training,
validation or evaluation run; the env arguments are the evaluation's,
``examples/evaluate_exploration.py``), and reports for every crash:

* the position error [m] at the crash against the episode's largest and median error (is a
  crash an estimation failure, the robot steering by a lost estimate?), and how many steps the
  robot drove with an error above 0.5 m before it crashed (how long it survived lost);
* for the policy, over the last 10 steps: its raw residual (``|r| <= 1``, applied as
  ``clip(greedy + 0.5 r, -1, 1)``), the applied speed, and the proximity ring's nearest true
  wall [m] (the sensor it reads and greedy does not).

It answers whether the policy crashes because its residual lacks authority (a saturated
``|r| = 1``) or because it does not act on what the ring shows while its estimate is lost.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.evaluate import ENV_ID, baseline_env_kwargs, evaluate, model_policy, resolve_policy
from agents.train import TrainConfig

MODEL = "docs/results/exploration/residual_prox_acc02"
LAST = 10
#: Position error [m] above which a step counts as driven on a lost estimate.
LOST = 0.5


def _env_kwargs() -> dict[str, Any]:
    """The evaluation's env arguments for the model (random worlds, the default distribution)."""
    doc = json.loads(Path(MODEL, "config.json").read_text())
    kw = TrainConfig.from_dict(doc["train"]).resolved_env_kwargs()
    kw["world"] = "random"
    kw.setdefault("config", {}).pop("random_world", None)
    return kw


def run_policy(seeds: range) -> list[dict[str, Any]]:
    """Per episode: crashed, per-step position errors, raw residuals, applied speed, ring."""
    spec = model_policy(MODEL)
    env = gym.make(ENV_ID, **_env_kwargs())
    if spec.wrapper is not None:
        env = spec.wrapper(env)
    out = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        pol = spec.factory(env, s)
        done = crashed = False
        err, res, speed, ring = [], [], [], []
        while not done:
            a, _ = pol.predict(obs, state=None, episode_start=None, deterministic=True)
            ring.append(float(np.min(obs["proximity"])))
            obs, _, term, trunc, info = env.step(a)
            done, crashed = bool(term or trunc), bool(term)
            err.append(float(info["pose_error"]))
            res.append(np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0))
            speed.append(float(info["applied_action"][0]))
        out.append(
            {
                "seed": s,
                "crashed": crashed,
                "err": np.asarray(err),
                "res": np.asarray(res),
                "speed": np.asarray(speed),
                "ring": np.asarray(ring),
            }
        )
    env.close()
    return out


def crash_rows(name: str, eps: list[tuple[bool, np.ndarray]]) -> list[str]:
    """Markdown rows on the crashes of one driver (``(crashed, errors)`` per episode)."""
    crashed = [e for c, e in eps if c]
    if not crashed:
        return [f"| {name} | 0 of {len(eps)} | | | | |"]
    at = np.array([e[-1] for e in crashed])
    top = np.array([e[-1] >= e.max() - 1e-12 for e in crashed])
    med = np.array([np.median(e) for e in crashed])
    lost = np.array([int(np.count_nonzero(e > LOST)) for e in crashed])
    return [
        f"| {name} | {len(crashed)} of {len(eps)} | {np.median(at):.2f} "
        f"[{at.min():.2f}, {at.max():.2f}] | {np.median(med):.2f} | {top.sum()} of {len(crashed)} "
        f"| {np.median(lost):.0f} [{np.percentile(lost, 25):.0f}, {np.percentile(lost, 75):.0f}] |"
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=900000)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    seeds = range(args.seed, args.seed + args.episodes)
    pol = run_policy(seeds)
    greedy = evaluate(
        resolve_policy("greedy"),
        args.episodes,
        args.seed,
        env_kwargs=baseline_env_kwargs(_env_kwargs()),
    )
    g_eps = [(e.collided, np.asarray(e.pose_errors)) for e in greedy.episodes]
    all_res = np.concatenate([e["res"] for e in pol])
    last = [e for e in pol if e["crashed"]]
    lines = [
        "# The steps before a crash: the shipped policy and the greedy explorer",
        "",
        f"{args.episodes} random-world episodes, seeds {seeds[0]}-{seeds[-1]} (diagnostic seeds, "
        "used by no training, validation or evaluation run), the evaluation's env arguments; "
        "`python docs/results/exploration/crash_anatomy.py "
        f"--episodes {args.episodes}`.",
        "",
        "| driver | crashes | position error at the crash [m], median [min, max] | "
        "median error of those episodes [m] | crashes at the episode's largest error | "
        f"steps driven with error > {LOST} m before the crash, median [IQR] |",
        "|---|---|---|---|---|---|",
        *crash_rows("policy", [(e["crashed"], e["err"]) for e in pol]),
        *crash_rows("greedy", g_eps),
        "",
        f"The policy's raw residual over all {all_res.shape[0]} steps: |r| > 0.95 on "
        f"{np.mean(np.abs(all_res[:, 0]) > 0.95):.3f} of the steps for speed and "
        f"{np.mean(np.abs(all_res[:, 1]) > 0.95):.3f} for steering "
        f"(99th percentile of |r|: speed {np.percentile(np.abs(all_res[:, 0]), 99):.2f}, "
        f"steering {np.percentile(np.abs(all_res[:, 1]), 99):.2f}).",
        "",
    ]
    if last:
        tail_res = np.concatenate([e["res"][-LAST:] for e in last])
        tail_speed = np.concatenate([e["speed"][-LAST:] for e in last])
        ring0 = np.array([e["ring"][-LAST] for e in last])
        ring1 = np.array([e["ring"][-1] for e in last])
        lines += [
            f"Over the last {LAST} steps before the policy's {len(last)} crashes: |r| at most "
            f"{np.abs(tail_res).max():.2f} (speed residual median "
            f"{np.median(tail_res[:, 0]):+.2f}, "
            f"|steering residual| median {np.median(np.abs(tail_res[:, 1])):.2f}); applied speed "
            f"median {np.median(tail_speed):+.2f} (action units, +1 = 1 m/s, -1 = stopped); "
            f"the ring's nearest true wall {np.median(ring0):.2f} m {LAST} steps before the "
            f"crash and {np.median(ring1):.2f} m one step before (medians).",
        ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
