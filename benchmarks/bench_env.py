"""Speed of ``GRRSlam-v0``: ``env.step`` and the ``rgb_array`` frame (medians, one core).

    .venv/bin/python benchmarks/bench_env.py            # one lap (about 1,750 steps) per case
    .venv/bin/python benchmarks/bench_env.py --quick    # 400 steps per case

Scenario: the paper world, one lap driven by the truth-driven waypoint autopilot (its actions
are recorded once, then replayed, so the policy's cost is not timed), FastSLAM 2.0 with 50
particles. Each ``env.step`` is timed with ``perf_counter``; printed are the median and the
interquartile range [ms] and the median rate [steps/s] (target: >= 2,000 steps/s, i.e. the env
is not the bottleneck beside PPO's ~0.6 ms a step).

The step is split into its parts, each timed alone on the same lap: the simulator
(``RobotSim.step``: motion, collision test, sensor with occlusion), the filter
(``FastSLAM2.step``), its ``belief()`` snapshot, and the env's own work (observation, the
reward's log-dets, info) on each step's belief. The frame time is the median over frames drawn
every 10th step of the lap.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from agents.policies import WaypointAutopilot
from grr_env.env import GRRSlamEnv
from grr_env.simulate import RobotSim


def _q(ts: list[float]) -> tuple[float, float, float]:
    a = np.asarray(ts) * 1e3
    return float(np.median(a)), float(np.percentile(a, 25)), float(np.percentile(a, 75))


def _fmt(name: str, ts: list[float]) -> str:
    med, q1, q3 = _q(ts)
    return f"  {name:<34s} median {med:7.3f} ms   IQR [{q1:.3f}, {q3:.3f}]"


def record_actions(steps: int, seed: int) -> np.ndarray:
    """The truth-driven autopilot's actions over ``steps`` steps of the paper lap."""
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


def bench_case(resampler: str, actions: np.ndarray, seed: int) -> None:
    env = GRRSlamEnv(filter="fastslam2", resampler=resampler, n_particles=50)
    env.reset(seed=seed)
    step_ts: list[float] = []
    own_ts: list[float] = []
    for a in actions:
        t0 = time.perf_counter()
        env.step(a)
        t1 = time.perf_counter()
        # the env's own work on this step's belief, timed again alone: observation, the
        # reward's log-dets and the info dict (private helpers: this is a profile)
        b = env.belief
        env.belief_observation(b)
        env._landmark_logdets(b)
        env._pose_logdet(b)
        env._info(b, env.true_pose, {}, False, np.zeros(2), 0)
        t2 = time.perf_counter()
        step_ts.append(t1 - t0)
        own_ts.append(t2 - t1)

    # the parts, on the same lap
    env.reset(seed=seed)
    sim = RobotSim(env.world, env.sim_config, np.random.default_rng(seed), env.true_pose)
    flt = env.filter
    sim_ts: list[float] = []
    flt_ts: list[float] = []
    bel_ts: list[float] = []
    dt = env.sim_config.dt
    drive = env.drive_spec()
    for a in actions:
        cmd = drive.action_to_command(a)
        t0 = time.perf_counter()
        s = sim.step(cmd)
        t1 = time.perf_counter()
        flt.step(s.noisy_control, s.observations, dt)
        t2 = time.perf_counter()
        flt.belief()
        t3 = time.perf_counter()
        sim_ts.append(t1 - t0)
        flt_ts.append(t2 - t1)
        bel_ts.append(t3 - t2)
    med = _q(step_ts)[0]
    print(f"fastslam2 + {resampler}, N = 50, {len(step_ts)} steps")
    print(_fmt("env.step", step_ts) + f"   -> {1e3 / med:,.0f} steps/s")
    print(_fmt("  simulator (RobotSim.step)", sim_ts))
    print(_fmt("  filter.step", flt_ts))
    print(_fmt("  filter.belief()", bel_ts))
    print(_fmt("  env's own (obs, reward, info)", own_ts))


def bench_frames(actions: np.ndarray, seed: int) -> None:
    env = GRRSlamEnv(resampler="grr", render_mode="rgb_array")
    env.reset(seed=seed)
    env.render()  # font and background caches
    ts: list[float] = []
    frame = None
    for t, a in enumerate(actions):
        env.step(a)
        if t % 10 == 0:
            t0 = time.perf_counter()
            frame = env.render()
            ts.append(time.perf_counter() - t0)
    assert frame is not None
    print(f"rgb_array frame {frame.shape[1]}x{frame.shape[0]}, {len(ts)} frames")
    print(_fmt("env.render()", ts))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="400 steps per case")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    steps = 400 if args.quick else 100_000
    actions = record_actions(steps, args.seed)
    for resampler in ("grr", "rsr"):
        bench_case(resampler, actions, args.seed)
    bench_frames(actions, args.seed)


if __name__ == "__main__":
    main()
