"""Train a small exploration policy on GRRSlam-v0 and compare it with the random policy.

Run from the project root (a few minutes on two cores)::

    .venv/bin/python examples/train_exploration.py                 # train, then evaluate
    .venv/bin/python examples/train_exploration.py --skip-training # evaluate an existing run

What it does:

1. Trains PPO (:mod:`agents.train`: 2 sub-process envs, one torch thread, the ``exploration``
   reward preset of :mod:`agents.rewards`, the belief observation plus 16 wall ranges from the
   estimated pose, :mod:`agents.observations`) on the paper world with FastSLAM 2.0 + GRR,
   50 particles, and saves ``OUT/model.zip`` and ``OUT/config.json``.
2. Evaluates the trained policy and the random policy on the same episode seeds (1000, 1001,
   ...; not the training seeds) with the same env, once with RSR and once with GRR
   (:func:`agents.evaluate.evaluate_paired`).
3. Prints, per filter, trained versus random (landmarks discovered, RMS pose error, ...) with
   the paired differences over seeds (bootstrap 95% interval, Wilcoxon signed-rank p), and, for
   the trained policy, GRR versus RSR.

The RMS pose error is the comparison harness's per-run RMS over the episode's steps
(:func:`grr_env.metrics.run_rms`). Episodes end at a collision, so a policy that crashes early
also stops accumulating drift: the random policy's short episodes flatter its RMS error. The
script therefore also prints the error over the *first* ``K`` steps of each episode, ``K`` the
shorter of the two policies' episode lengths on that seed (both policies then drove for the same
time); both readings are reported, whichever way they fall.

Measured (defaults: 60,416 PPO steps, seed 0, trained in 148 s on two shared cores; 20 paired
episodes, seeds 1000-1019; one seed gives one result, only the wall-clock time varies):

=======================  ==============  ==============  =================================
RSR belief               trained PPO     random          trained - random [95% CI], p
=======================  ==============  ==============  =================================
landmarks discovered     26.4            7.4             +19.0 [+16.6, +21.2], p < 1e-4
RMS pose error [m]       0.184           0.022           +0.162 [+0.103, +0.225]
RMS pose error, first K  0.0237          0.0220          +0.0017 [-0.0041, +0.0086], p 0.70
steps (collisions)       871 (20/20)     106 (20/20)
=======================  ==============  ==============  =================================

With GRR belief: landmarks 27.4 vs 7.4; RMS pose error 0.206 vs 0.021 m; first K 0.0224 vs
0.0206 m (p 0.93). So the policy explores far better than the random one (and drives 8x
longer), but it does **not** beat it on pose error: over whole episodes its error is larger
(it drives 80 m, the random policy 5 m before it hits a wall) and over the same driving time
the two are level. The reward preset has no accuracy term (see :mod:`agents.rewards` for why).
The trained policy with GRR minus with RSR, same seeds: landmarks +1.0 [-2.4, +4.5] (p 0.96),
RMS pose error +0.022 m [-0.064, +0.102] (p 0.50): no difference resolved at n = 20.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate import (
    EvalReport,
    PolicySpec,
    baseline,
    evaluate_paired,
    format_paired,
    model_policy,
)
from agents.train import TrainConfig, train
from grr_env.study.stats import paired_mean_difference

METRICS_SHOWN: tuple[tuple[str, str], ...] = (
    ("landmarks", "landmarks discovered"),
    ("pose_rms", "RMS pose error [m]"),
    ("map_error", "final map error [m]"),
    ("collided", "collision rate"),
    ("steps", "steps"),
    ("ret", "return"),
)


def first_k_pose_rms(spec: PolicySpec, env_kwargs: dict[str, Any], seed: int, k: int) -> float:
    """RMS pose error [m] over the first ``k`` steps of the episode with ``seed``."""
    import gymnasium as gym

    env: Any = gym.make("GRRSlam-v0", **env_kwargs)
    if spec.wrapper is not None:
        env = spec.wrapper(env)
    obs, _ = env.reset(seed=seed)
    policy = spec.factory(env, seed)
    errs: list[float] = []
    for _ in range(k):
        action, _ = policy.predict(obs, deterministic=spec.deterministic)
        obs, _, term, trunc, info = env.step(action)
        errs.append(float(info["pose_error"]))
        if term or trunc:
            break
    env.close()
    return float(np.sqrt(np.mean(np.square(errs))))


def compare(trained: EvalReport, rand: EvalReport) -> list[str]:
    """Lines: trained vs random per metric, paired over seeds."""
    lines = []
    for m, label in METRICS_SHOWN:
        d = paired_mean_difference(trained.values(m), rand.values(m))
        lines.append(
            f"  {label:<22} trained {d.treatment:8.4g}   random {d.baseline:8.4g}   "
            f"diff {d.diff:+.4g} [{d.diff_low:+.4g}, {d.diff_high:+.4g}]  p = {d.p:.3g}"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/train_exploration"))
    ap.add_argument("--timesteps", type=int, default=60_000)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--eval-seed", type=int, default=1000)
    ap.add_argument("--skip-training", action="store_true")
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    args = ap.parse_args()

    if not args.skip_training:
        cfg = TrainConfig(
            algo="ppo",
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            seed=args.seed,
            progress_bar=args.progress,
        )
        t0 = time.perf_counter()
        res = train(cfg, args.out)
        print(
            f"trained {res.model.num_timesteps} steps in {time.perf_counter() - t0:.0f} s "
            f"-> {res.model_path}"
        )

    spec = model_policy(args.out)
    env_kwargs = dict(spec.env_kwargs)  # the run's env (reward preset included)
    env_kwargs.pop("resampler", None)
    rand = baseline("random")
    t0 = time.perf_counter()
    trained = evaluate_paired(spec, ("rsr", "grr"), args.episodes, args.eval_seed, env_kwargs)
    randoms = evaluate_paired(rand, ("rsr", "grr"), args.episodes, args.eval_seed, env_kwargs)
    print(f"evaluated in {time.perf_counter() - t0:.0f} s\n")

    summary: dict[str, Any] = {}
    for name in ("rsr", "grr"):
        t, r = trained.reports[name], randoms.reports[name]
        print(f"== {name}: trained PPO vs random, {args.episodes} paired episodes ==")
        print("\n".join(compare(t, r)))
        kw = {**env_kwargs, "resampler": name}
        ks = [min(a.steps, b.steps) for a, b in zip(t.episodes, r.episodes, strict=True)]
        t_k = [first_k_pose_rms(spec, kw, e.seed, k) for e, k in zip(t.episodes, ks, strict=True)]
        r_k = [first_k_pose_rms(rand, kw, e.seed, k) for e, k in zip(r.episodes, ks, strict=True)]
        d = paired_mean_difference(t_k, r_k)
        print(
            f"  {'RMS pose error, first K':<22} trained {d.treatment:8.4g}   random "
            f"{d.baseline:8.4g}   diff {d.diff:+.4g} [{d.diff_low:+.4g}, {d.diff_high:+.4g}]  "
            f"p = {d.p:.3g}   (K = {int(np.mean(ks))} steps on average)\n"
        )
        summary[name] = {
            "trained": t.summary,
            "random": r.summary,
            "first_k_pose_rms": {"trained": d.treatment, "random": d.baseline, "p": d.p},
        }
    print("== the trained policy with RSR and with GRR belief ==")
    print(format_paired(trained).split("\n\n")[-1])
    (args.out / "example_results.json").write_text(
        json.dumps(
            {"summary": summary, "trained": trained.as_dict(), "random": randoms.as_dict()},
            indent=2,
            default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o),
        )
        + "\n"
    )
    print(f"\nwrote {args.out / 'example_results.json'}")
    assert all(math.isfinite(e.ret) for e in trained.reports["rsr"].episodes)


if __name__ == "__main__":
    main()
