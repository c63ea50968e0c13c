"""``grr-slam train`` and ``grr-slam evaluate``, registered through the ``grr_slam.commands``
entry-point group (see :mod:`grr_env.cli`).

::

    grr-slam train --algo ppo --timesteps 50000 --n-envs 2 --seed 0 --out runs/ppo
    grr-slam evaluate runs/ppo --episodes 10 --resampler rsr,grr
    grr-slam evaluate greedy --episodes 10 --resampler rsr,grr --json greedy.json

Errors (an unknown algorithm, a missing model file, a model whose observation space does not
match the env, a model file whose weights are not plain tensors) exit with status 2 and a
one-line message naming the problem. A model is loaded with :func:`agents.train.load_model`,
which never unpickles the file (:mod:`agents.safe_load`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from grr_env.cli_types import non_negative_int, positive_float, positive_int


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("expected a JSON object")
    return value


def _add_env_args(p: argparse.ArgumentParser, resampler_help: str) -> None:
    g = p.add_argument_group("environment (GRRSlam-v0 arguments)")
    g.add_argument("--filter", help="fastslam1 | fastslam2 (env default: fastslam2)")
    g.add_argument("--resampler", help=resampler_help)
    g.add_argument("--n-particles", type=positive_int, help="particle count (env default: 50)")
    g.add_argument("--world", help="built-in world name, world JSON path, or 'random'")
    g.add_argument("--route", help="route name (env default: lap)")
    g.add_argument("--max-steps", type=positive_int, help="episode truncation step count")
    g.add_argument(
        "--env-config",
        type=_json_object,
        default=None,
        help='JSON object merged into the env config, e.g. \'{"reward": {"step": -0.01}}\'; '
        "with evaluate, null removes a model's own setting (e.g. '{\"random_world\": null}': "
        "the env's default random worlds for a model trained on other ones)",
    )


def _env_kwargs(args: argparse.Namespace, with_resampler: bool) -> dict[str, Any]:
    kw: dict[str, Any] = {}
    for name in ("filter", "n_particles", "world", "route") + (
        ("resampler",) if with_resampler else ()
    ):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    config: dict[str, Any] = dict(args.env_config or {})
    if args.max_steps is not None:
        config["max_steps"] = args.max_steps
    if config:
        kw["config"] = config
    return kw


# ---------------------------------------------------------------------------------- train


def _cmd_train(args: argparse.Namespace) -> int:
    from agents.train import ALGORITHMS, TrainConfig, train

    if args.algo not in ALGORITHMS:
        raise ValueError(f"--algo: unknown algorithm {args.algo!r}; valid: {', '.join(ALGORITHMS)}")
    cfg = TrainConfig(
        algo=args.algo,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=_env_kwargs(args, with_resampler=True),
        reward=args.reward,
        wall_rays=args.wall_rays,
        algo_kwargs=args.algo_kwargs or {},
        vec_env=args.vec_env,
        start_method=args.start_method,
        checkpoint_every=args.checkpoint_every or None,
        tensorboard=args.tensorboard,
        progress_bar=args.progress,
        torch_threads=args.torch_threads,
        verbose=args.verbose,
        base_policy=None if args.base_policy == "none" else args.base_policy,
        residual_scale=args.residual_scale,
        base_cruise=args.base_cruise,
        residual_max_speedup=args.residual_max_speedup,
        max_minutes=args.max_minutes,
        validate_every=args.validate_every or None,
        validation_episodes=args.validation_episodes,
        validation_seed=args.validation_seed,
        validation_select=args.validation_select,
        shaping=args.shaping or {},
    )
    res = train(cfg, args.out)
    print(f"saved {res.model_path} and {res.config_path}")
    return 0


def register_train(subparsers: Any) -> None:
    """Add ``grr-slam train``."""
    p = subparsers.add_parser(
        "train",
        help="train PPO or SAC on GRRSlam-v0",
        description="Train a stable-baselines3 agent on GRRSlam-v0; writes OUT/model.zip and "
        "OUT/config.json (the env configuration), checkpoints and optional TensorBoard logs.",
    )
    # validated in _cmd_train (not argparse choices) so the message names the valid algorithms
    p.add_argument("--algo", default="ppo", help="ppo | sac (default: ppo)")
    p.add_argument("--timesteps", type=positive_int, default=50_000, help="total env steps")
    p.add_argument("--n-envs", type=positive_int, default=2, help="parallel envs (default 2)")
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the model; env k gets seed + k"
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--vec-env",
        choices=("auto", "subproc", "dummy", "native"),
        default="auto",
        help="auto: SubprocVecEnv when --n-envs > 1, else DummyVecEnv; native: one batched "
        "GRRSlamVectorEnv in this process (also --vec native)",
    )
    p.add_argument(
        "--start-method",
        choices=("forkserver", "spawn"),
        default=None,
        help="SubprocVecEnv start method (default: SB3's, forkserver)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=non_negative_int,
        default=0,
        help="checkpoint every N timesteps (0: none)",
    )
    p.add_argument(
        "--max-minutes",
        type=positive_float,
        default=None,
        help="stop after this many minutes of wall clock (config.json records the timesteps "
        "done)",
    )
    p.add_argument(
        "--validate-every",
        type=non_negative_int,
        default=0,
        help="validate the deterministic policy every N timesteps and ship the best model "
        "(0: ship the final one; agents.validation)",
    )
    p.add_argument(
        "--validation-episodes",
        type=positive_int,
        default=20,
        help="episodes per validation",
    )
    p.add_argument(
        "--validation-seed",
        type=non_negative_int,
        default=100_000,
        help="first validation episode seed (keep it apart from evaluation seeds)",
    )
    p.add_argument(
        "--validation-select",
        choices=("return", "goals"),  # agents.validation.SELECT_RULES (tested)
        default="return",
        help="model selection: the best mean return, or the exploration goals against the "
        "greedy explorer on the same episodes, equal-time pose error first (agents.validation)",
    )
    p.add_argument("--tensorboard", action="store_true", help="log to OUT/tb")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="progress bar (default: on a terminal)",
    )
    p.add_argument(
        "--algo-kwargs",
        type=_json_object,
        default=None,
        help="JSON hyper-parameters, e.g. '{\"learning_rate\": 1e-4}'",
    )
    p.add_argument(
        "--reward",
        default="exploration",
        help="reward preset: exploration (default; see agents.rewards) or env (the env's "
        "default weights)",
    )
    p.add_argument(
        "--wall-rays",
        type=non_negative_int,
        default=16,
        help="rays of the wall-range observation added to the belief (0: belief only)",
    )
    p.add_argument(
        "--base-policy",
        default="none",
        choices=("none", "greedy", "greedy_relocalise"),  # agents.residual.BASE_POLICIES (tested)
        help="none: the policy drives; greedy: it learns a residual on the greedy frontier "
        "explorer (agents.residual); greedy_relocalise: on the explorer that also relocalises "
        "on the proximity ring's lost signal (needs the egocentric observation with the ring)",
    )
    p.add_argument(
        "--shaping",
        type=_json_object,
        default=None,
        help='training-only shaping weights over the preset\'s, e.g. \'{"residual": 0.5}\' '
        "(clearance: egocentric observation; residual: with --base-policy, agents.residual)",
    )
    p.add_argument(
        "--residual-scale",
        type=positive_float,
        default=1.0,
        help="with --base-policy: applied action = clip(base + scale * policy action, -1, 1)",
    )
    p.add_argument(
        "--base-cruise",
        type=positive_float,
        default=1.0,
        help="with --base-policy: the base explorer's cruise speed as a fraction of the env's, "
        "in (0, 1] (default 1)",
    )
    p.add_argument(
        "--residual-max-speedup",
        type=float,
        default=None,
        help="with --base-policy: the most the residual may add to the explorer's speed action "
        "(>= 0; 0: never faster than the explorer; default: no bound)",
    )
    p.add_argument(
        "--torch-threads",
        type=positive_int,
        default=1,
        help="torch CPU threads (torch.set_num_threads)",
    )
    p.add_argument(
        "--verbose", type=int, choices=(0, 1, 2), default=0,
        help="stable-baselines3 log level: 0 quiet, 1 training info, 2 debug",
    )  # fmt: skip
    _add_env_args(p, "resampler to train with (env default: grr)")
    p.set_defaults(func=_cmd_train)


# ---------------------------------------------------------------------------------- evaluate


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from agents.evaluate import (
        evaluate,
        evaluate_paired,
        format_paired,
        format_report,
        resolve_policy,
    )

    spec = resolve_policy(args.policy, algo=args.algo)
    if not args.deterministic:
        from dataclasses import replace

        spec = replace(spec, deterministic=False)
    env_kwargs = _env_kwargs(args, with_resampler=False)
    resamplers = [r.strip() for r in (args.resampler or "").split(",") if r.strip()]

    def progress(label: str, i: int, r: Any) -> None:
        if args.quiet:
            return
        pe = f"{r.pose_rms:.3f}" if math.isfinite(r.pose_rms) else "nan"
        print(
            f"  [{label}] episode {i + 1}/{args.episodes} seed {r.seed}: return {r.ret:.2f}, "
            f"landmarks {r.landmarks}, RMS pose error {pe} m, steps {r.steps}"
            + (", collided" if r.collided else ""),
            file=sys.stderr,
        )

    doc: dict[str, Any]
    if len(resamplers) >= 2:
        paired = evaluate_paired(spec, resamplers, args.episodes, args.seed, env_kwargs, progress)
        print(format_paired(paired))
        doc = paired.as_dict()
    else:
        if resamplers:
            env_kwargs["resampler"] = resamplers[0]
        label = resamplers[0] if resamplers else "env"
        report = evaluate(
            spec, args.episodes, args.seed, env_kwargs, lambda i, r: progress(label, i, r)
        )
        print(format_report(report))
        doc = report.as_dict()
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
        print(f"wrote {args.json}")
    return 0


def _json_default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def register_evaluate(subparsers: Any) -> None:
    """Add ``grr-slam evaluate``."""
    p = subparsers.add_parser(
        "evaluate",
        help="evaluate a trained model or a baseline policy on GRRSlam-v0",
        description="Evaluate MODEL (a run directory or .zip) or a baseline (autopilot, random, "
        "greedy): return, landmarks discovered, pose and map error, NEES, collisions. With "
        "--resampler rsr,grr the same policy and seeds run with each resampler and the paired "
        "differences are reported.",
    )
    p.add_argument(
        "policy", metavar="MODEL|autopilot|random|greedy",
        help="a trained run directory or its model.zip (loaded without unpickling), "
        "or a scripted policy by name",
    )  # fmt: skip
    p.add_argument(
        "--episodes", type=positive_int, default=10, help="episodes per policy and resampler"
    )
    p.add_argument(
        "--seed",
        type=non_negative_int,
        default=1000,
        help="first episode seed (default 1000, apart from training seeds)",
    )
    p.add_argument(
        "--algo",
        default=None,
        help="ppo | sac, for a model without config.json: the network is then rebuilt from the "
        "training defaults (the model file is never unpickled; see agents.safe_load)",
    )
    p.add_argument(
        "--deterministic",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="deterministic actions of a learned policy (default)",
    )
    p.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    p.add_argument("--quiet", action="store_true", help="no per-episode lines")
    _add_env_args(p, "comma-separated resamplers, e.g. rsr,grr (two or more: paired comparison)")
    p.set_defaults(func=_cmd_evaluate)


__all__ = ["register_evaluate", "register_train"]
