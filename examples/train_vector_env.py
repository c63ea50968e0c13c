"""Train PPO on the native vector env (many GRRSlam worlds in one process) and evaluate it.

Run from the project root::

    .venv/bin/python examples/train_vector_env.py                     # 16 envs, 200k steps
    .venv/bin/python examples/train_vector_env.py --n-envs 32 --timesteps 500000
    .venv/bin/python examples/train_vector_env.py --skip-training     # evaluate an existing run

The same run from the command line: ``grr-slam train --vec native --n-envs 16 --timesteps
200000 --out runs/train_vector_env``.

What it does:

1. Trains PPO (:mod:`agents.train`'s defaults: the ``exploration`` reward preset, the belief
   observation plus 16 wall ranges, one torch thread) on the paper world with FastSLAM 2.0 +
   GRR, 50 particles, with ``vec_env="native"``: all ``--n-envs`` envs live in one
   :class:`grr_env.vector_env.GRRSlamVectorEnv` stepped in one batched call
   (:mod:`agents.native_vec` adapts it to SB3), instead of one sub-process per env. Prints the
   training throughput [timesteps/s].
2. Evaluates the trained policy and the random policy on the same episode seeds (1000, ...;
   not the training seeds) with single envs (:func:`agents.evaluate.evaluate_paired`) and
   prints landmarks discovered, RMS pose error and steps, with the paired difference.

The policy trained here is an ordinary SB3 model: it runs on ``gym.make("GRRSlam-v0")``
unchanged (the vector env's sub-envs are the single env, tested to 1e-6).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from agents.evaluate import baseline, evaluate_paired, model_policy
from agents.train import TrainConfig, train
from grr_env.study.stats import paired_mean_difference

METRICS = (("landmarks", "landmarks discovered"), ("pose_rms", "RMS pose error [m]"),
           ("steps", "steps"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/train_vector_env"))
    ap.add_argument("--timesteps", type=int, default=200_000)
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--eval-seed", type=int, default=1000)
    ap.add_argument("--skip-training", action="store_true")
    args = ap.parse_args()

    if not args.skip_training:
        cfg = TrainConfig(
            algo="ppo", timesteps=args.timesteps, n_envs=args.n_envs, seed=args.seed,
            vec_env="native",
        )
        t0 = time.perf_counter()
        res = train(cfg, args.out)
        dt = time.perf_counter() - t0
        print(
            f"trained {res.model.num_timesteps} steps on {args.n_envs} native envs in "
            f"{dt:.0f} s ({res.model.num_timesteps / dt:,.0f} timesteps/s) -> {res.model_path}"
        )

    spec = model_policy(args.out)
    env_kwargs = dict(spec.env_kwargs)
    env_kwargs.pop("resampler", None)
    trained = evaluate_paired(spec, ("grr",), args.episodes, args.eval_seed, env_kwargs)
    rand = evaluate_paired(baseline("random"), ("grr",), args.episodes, args.eval_seed,
                           env_kwargs)
    t, r = trained.reports["grr"], rand.reports["grr"]
    print(f"== trained PPO vs random, {args.episodes} paired episodes (GRR belief) ==")
    for metric, label in METRICS:
        d = paired_mean_difference(t.values(metric), r.values(metric))
        print(
            f"  {label:<22} trained {d.treatment:8.4g}   random {d.baseline:8.4g}   "
            f"diff {d.diff:+.4g} [{d.diff_low:+.4g}, {d.diff_high:+.4g}]  p = {d.p:.3g}"
        )


if __name__ == "__main__":
    main()
