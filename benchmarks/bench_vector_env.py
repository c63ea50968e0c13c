"""Throughput of the native vector env ``GRRSlamVectorEnv`` against one ``GRRSlamEnv`` (one thread).

    .venv/bin/python benchmarks/bench_vector_env.py                 # K = 1, 8, 32, 128
    .venv/bin/python benchmarks/bench_vector_env.py --quick         # fewer rounds
    .venv/bin/python benchmarks/bench_vector_env.py --ppo           # + PPO timesteps/s
    .venv/bin/python benchmarks/bench_vector_env.py --observation egocentric --k 32

Scenario: the paper world, FastSLAM 2.0 (or ``--filter``) with GRR (or ``--resampler``), 50
particles; the actions are the truth-driven waypoint autopilot's over the first ``--steps`` steps
of the lap, recorded once and replayed (every sub-env gets the same action; seeds differ), so the
policy's cost is not timed. Sub-envs that end are autoreset (next-step mode).

Timing: ``rounds`` rounds; in each, the single env and every ``K`` are timed over the same
action block (interleaved, so load changes on a shared machine hit all cases alike). Printed per
case: the median and the interquartile range of the aggregate rate [env-steps/s] over rounds
(wall clock) and its median ratio to the single env's rate *in the same round*, and the same
three for the rate per CPU-second of this process (``time.process_time``: what one thread
does when it has the core to itself; on a shared machine the wall-clock rate is lower).
Goal (issue 12): >= 20,000 env-steps/s at K = 32, >= 10x the single env, 128 envs within 2 GB.

Memory per env: the batch's state arrays (``GRRSlamVectorEnv.memory_bytes() / K``) and the
process's resident-set growth when a K = 128 vector env is built, reset and stepped, / 128.

``--ppo``: stable-baselines3 PPO (``MultiInputPolicy``, default hyper-parameters but
``n_steps=256``, one torch thread) trained for ``--ppo-steps`` timesteps on the native vector
env (SB3 adapter, ``agents.native_vec``) and on today's ``SubprocVecEnv`` with the same number of
envs; printed: the median, interquartile range and extremes of the timesteps/s of
``model.learn`` over ``--ppo-rounds`` rounds (the two cases interleaved, so load changes hit
both), and the per-round ratio. The first 1,024 timesteps, which include numba and torch
warm-up, are not timed.
"""

from __future__ import annotations

import argparse
import resource
import time
from typing import Any

import numpy as np

from grr_env.env import GRRSlamEnv
from grr_env.vector_env import GRRSlamVectorEnv


def record_actions(steps: int, seed: int) -> np.ndarray:
    """The truth-driven autopilot's actions over ``steps`` steps of the paper lap."""
    from agents.policies import WaypointAutopilot

    env = GRRSlamEnv(resampler="rsr")
    pilot = WaypointAutopilot.from_env(env, pose_source="truth")
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        a, _ = pilot.predict(obs)
        out.append(a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    return np.asarray(out, dtype=np.float32)


def time_single(env: GRRSlamEnv, actions: np.ndarray) -> tuple[float, float]:
    """``(wall, cpu)`` seconds for ``len(actions)`` steps of one env (reset on episode end,
    not timed apart)."""
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return time.perf_counter() - t0, time.process_time() - c0


def time_vector(venv: GRRSlamVectorEnv, actions: np.ndarray) -> tuple[float, float]:
    """``(wall, cpu)`` seconds for ``len(actions)`` batched steps of ``venv`` (every sub-env
    the same action)."""
    k = venv.num_envs
    batch = np.repeat(actions[:, None, :], k, axis=1)
    t0, c0 = time.perf_counter(), time.process_time()
    for a in batch:
        venv.step(a)
    return time.perf_counter() - t0, time.process_time() - c0


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The env's keyword arguments of the benchmark (filter, resampler, N, observation)."""
    return {"filter": args.filter, "resampler": args.resampler, "n_particles": args.n_particles,
            "config": {"observation": args.observation}}


def rss_mb() -> float:
    """Peak resident set size of this process [MB] (Linux: ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_steps(args: argparse.Namespace) -> None:
    kw = env_kwargs(args)
    actions = record_actions(args.warmup + args.steps, seed=0)
    warm, block = actions[: args.warmup], actions[args.warmup :]
    single = GRRSlamEnv(**kw)
    single.reset(seed=0)
    time_single(single, warm)
    ks = [int(x) for x in args.k.split(",")]
    venvs = {}
    for k in ks:
        v = GRRSlamVectorEnv(num_envs=k, **kw)
        v.reset(seed=0)
        time_vector(v, warm)
        venvs[k] = v
    names = ["single"] + [f"K={k}" for k in ks]
    rates: dict[str, list[float]] = {name: [] for name in names}
    cpu_rates: dict[str, list[float]] = {name: [] for name in names}
    ratios: dict[int, list[float]] = {k: [] for k in ks}
    for _ in range(args.rounds):
        wall, cpu = time_single(single, block)
        s = len(block) / wall
        rates["single"].append(s)
        cpu_rates["single"].append(len(block) / cpu)
        for k in ks:
            wall, cpu = time_vector(venvs[k], block)
            r = k * len(block) / wall
            rates[f"K={k}"].append(r)
            cpu_rates[f"K={k}"].append(k * len(block) / cpu)
            ratios[k].append(r / s)
    print(f"{args.filter} + {args.resampler}, N = {args.n_particles}, paper world, "
          f"{args.observation} observation, "
          f"{len(block)} steps x {args.rounds} rounds (one thread)")
    print(f"  {'case':<8s} {'wall env-steps/s':>17s} {'IQR':>18s} {'x single':>9s}"
          f" {'per CPU-s':>10s} {'IQR':>18s} {'x single':>9s} {'state MB/env':>13s}")
    single_cpu = np.asarray(cpu_rates["single"])
    for name, rs in rates.items():
        a = np.asarray(rs)
        c = np.asarray(cpu_rates[name])
        q1, q3 = np.percentile(a, [25, 75])
        c1, c3 = np.percentile(c, [25, 75])
        if name == "single":
            ratio, cpu_ratio, mem = "1.0", "1.0", ""
        else:
            k = int(name[2:])
            ratio = f"{np.median(ratios[k]):.1f}"
            cpu_ratio = f"{np.median(c / single_cpu):.1f}"
            mem = f"{venvs[k].memory_bytes() / k / 2**20:.2f}"
        print(f"  {name:<8s} {np.median(a):17,.0f} {f'[{q1:,.0f}, {q3:,.0f}]':>18s} {ratio:>9s}"
              f" {np.median(c):10,.0f} {f'[{c1:,.0f}, {c3:,.0f}]':>18s} {cpu_ratio:>9s}"
              f" {mem:>13s}")


def bench_memory(args: argparse.Namespace) -> None:
    kw = env_kwargs(args)
    before = rss_mb()
    v = GRRSlamVectorEnv(num_envs=128, **kw)
    v.reset(seed=0)
    a = np.zeros((128, 2), dtype=np.float32)
    for _ in range(50):
        v.step(a)
    after = rss_mb()
    print(f"  K = 128: peak RSS growth {after - before:.1f} MB "
          f"({(after - before) / 128:.2f} MB/env), process peak RSS {after:.0f} MB; "
          f"state arrays {v.memory_bytes() / 2**20:.1f} MB")


class PhaseTimer:
    """Exclusive time (``time.perf_counter``: cheap to read, unlike the process CPU clock) per
    labelled function: each wrapped call's time minus the time of the wrapped calls inside it,
    so the labels' times add up to the outermost call's. :meth:`unwrap` restores the
    functions."""

    def __init__(self) -> None:
        self.excl: dict[str, float] = {}
        self._stack: list[float] = []
        self._orig: list[tuple[Any, str, Any]] = []

    def wrap(self, obj: Any, name: str, label: str) -> None:
        f = getattr(obj, name)
        self._orig.append((obj, name, vars(obj).get(name)))

        def timed(*a: Any, **kw: Any) -> Any:
            self._stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return f(*a, **kw)
            finally:
                dt = time.perf_counter() - t0
                child = self._stack.pop()
                self.excl[label] = self.excl.get(label, 0.0) + dt - child
                if self._stack:
                    self._stack[-1] += dt

        setattr(obj, name, timed)

    def unwrap(self) -> None:
        for obj, name, orig in reversed(self._orig):
            if orig is None:  # a method found on the class: drop the instance attribute
                delattr(obj, name)
            else:
                setattr(obj, name, orig)
        self._orig = []


def bench_breakdown(args: argparse.Namespace) -> None:
    """Per env-step time of every part of ``GRRSlamVectorEnv.step`` at ``K = --breakdown``
    (medians over rounds, wall microseconds): the env's kernels and Python, the filter's
    kernels and Python. Each round also times the same block unwrapped (the wrappers' own cost
    is the difference of the totals)."""
    k = args.breakdown
    kw = env_kwargs(args)
    actions = record_actions(args.warmup + args.steps, seed=0)
    warm, block = actions[: args.warmup], actions[args.warmup :]
    v = GRRSlamVectorEnv(num_envs=k, **kw)
    v.reset(seed=0)
    time_vector(v, warm)
    per_round: list[dict[str, float]] = []
    plain: list[float] = []
    for _ in range(args.rounds):
        wall, _cpu = time_vector(v, block)  # unwrapped, the same block: the wrappers' cost
        plain.append(wall / (k * len(block)) * 1e6)
        pt = PhaseTimer()
        _wrap_phases(pt, v)
        time_vector(v, block)
        pt.unwrap()
        n = k * len(block)
        per_round.append({key: val / n * 1e6 for key, val in pt.excl.items()})
    keys = {key for r in per_round for key in r}
    med = {key: float(np.median([r.get(key, 0.0) for r in per_round])) for key in keys}
    labels = sorted(med, key=lambda key: -med[key])
    totals = [sum(r.values()) for r in per_round]
    print(f"breakdown at K = {k}: wall microseconds per env-step, median over {args.rounds} "
          f"rounds of {len(block)} steps: wrapped total {np.median(totals):.1f} us, unwrapped "
          f"{np.median(plain):.1f} us ({1e6 / np.median(plain):,.0f} env-steps/s wall)")
    for key in labels:
        print(f"  {med[key]:7.2f}  {key}")
    env = sum(med[key] for key in labels if key.startswith("env"))
    print(f"  env side {env:.1f} us, filter side {np.median(totals) - env:.1f} us (wrapped)")


def _wrap_phases(pt: PhaseTimer, v: GRRSlamVectorEnv) -> None:
    """Wrap every part of ``v.step`` (env kernels and Python, filter kernels and Python)."""
    import filters.batch as fbm
    from grr_env import vector_kernels as vk

    for name in ("move_and_sense", "draw_sim_noise", "add_noise", "rewards", "info_values",
                 "belief_logdets"):
        pt.wrap(vk, name, f"env kernel: {name}")
    pt.wrap(v, "_simulate", "env Python: _simulate")
    pt.wrap(v, "_rewards", "env Python: _rewards")
    pt.wrap(v, "_observe", "env: observation (_observe, builder kernel + float32 dict)")
    pt.wrap(v, "_info", "env Python: _info (copies, dict, masks)")
    pt.wrap(v, "_reset_env", "env Python: autoreset (_reset_env)")
    pt.wrap(v, "_after_reset", "env Python: autoreset (_after_reset)")
    for name in ("propose_and_fuse", "weigh_and_resample", "gather_particles",
                 "distinct_batch", "belief_moments_batch", "draw_pose_noise_batch",
                 "draw_resampling_uniforms"):
        if hasattr(fbm, name):
            pt.wrap(fbm, name, f"filter kernel: {name}")
    fb = v.filter_batch
    pt.wrap(fb, "step_unchecked", "filter Python: step (chunks, store reserve)")
    pt.wrap(fb, "_weigh_and_resample", "filter Python: _weigh_and_resample (capped GRR etc.)")
    pt.wrap(fb, "moments", "filter Python: moments")
    pt.wrap(fb, "reset_env", "filter Python: reset_env (generator, resampler)")
    pt.wrap(v, "step", "env Python: step (checks, flags, autoreset bookkeeping)")


def bench_ppo(args: argparse.Namespace) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.native_vec import make_native_vec_env

    torch.set_num_threads(1)
    kw = env_kwargs(args)
    n = args.ppo_envs
    cases = {
        "native": lambda: make_native_vec_env(n, seed=0, **kw),
        "subproc": lambda: make_vec_env(
            GRRSlamEnv, n_envs=n, seed=0, env_kwargs=kw, vec_env_cls=SubprocVecEnv
        ),
    }
    print(f"PPO (MultiInputPolicy, n_steps=256, {n} envs, one torch thread), "
          f"{args.ppo_rounds} interleaved rounds of {args.ppo_steps} timesteps after a "
          "1,024-step warm-up")
    models = {}
    for name, make in cases.items():
        venv = make()
        model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=256, seed=0, verbose=0,
                    device="cpu")
        model.learn(1024)
        models[name] = model
    rates: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.ppo_rounds):
        for name, model in models.items():
            t0 = time.perf_counter()
            model.learn(args.ppo_steps, reset_num_timesteps=False)
            rates[name].append(args.ppo_steps / (time.perf_counter() - t0))
    for name, r in rates.items():
        q1, med, q3 = np.percentile(r, [25, 50, 75])
        print(f"  {name:<8s} {med:8,.0f} timesteps/s  [IQR {q1:,.0f}, {q3:,.0f}; "
              f"min {min(r):,.0f}, max {max(r):,.0f}]")
    ratio = [a / b for a, b in zip(rates["native"], rates["subproc"], strict=True)]
    print(f"  native / subproc, per round: median {float(np.median(ratio)):.2f}x "
          f"[min {min(ratio):.2f}, max {max(ratio):.2f}]")
    for model in models.values():
        env = model.get_env()
        if env is not None:
            env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--filter", default="fastslam2")
    p.add_argument("--resampler", default="grr")
    p.add_argument("--n-particles", type=int, default=50)
    p.add_argument("--observation", default="belief", help="belief | egocentric")
    p.add_argument("--k", default="1,8,32,128", help="comma-separated K values")
    p.add_argument("--steps", type=int, default=200, help="steps per timed block")
    p.add_argument("--warmup", type=int, default=50)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--quick", action="store_true", help="3 rounds of 100 steps")
    p.add_argument("--ppo", action="store_true", help="also time PPO training")
    p.add_argument("--ppo-envs", type=int, default=8)
    p.add_argument("--ppo-steps", type=int, default=4096)
    p.add_argument("--ppo-rounds", type=int, default=5,
                   help="interleaved timed rounds per PPO case (median and spread printed)")
    p.add_argument("--ppo-only", action="store_true", help="only the PPO comparison")
    p.add_argument("--breakdown", type=int, default=0, metavar="K",
                   help="only the per env-step CPU time of every part of a step at this K")
    args = p.parse_args()
    if args.quick:
        args.rounds, args.steps = 3, 100
    if args.breakdown:
        bench_breakdown(args)
        return
    if not args.ppo_only:
        bench_memory(args)
        bench_steps(args)
    if args.ppo or args.ppo_only:
        bench_ppo(args)


if __name__ == "__main__":
    main()
