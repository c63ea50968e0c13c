"""Score the estimator inside a plain Gymnasium rollout loop: RSR against GRR.

    .venv/bin/python examples/rollout_scoring.py                      # 3 laps per resampler
    .venv/bin/python examples/rollout_scoring.py --episodes 10 --resamplers rsr,grr,systematic

Every episode is one lap of the paper world driven by the waypoint autopilot. The autopilot
steers from the *true* pose here (``pose_source="truth"``), so its actions do not depend on the
filter: for one seed every resampler's env sees the identical true trajectory and the identical
noisy odometry and measurements (the env draws the world's noise from its own seeded stream and
gives the filter a separate one), and the per-seed differences are paired comparisons. Steering
from the belief instead (``pose_source="belief"``, the honest baseline for agents) would let each
filter's errors change the path it is scored on.

Per episode: RMS pose error over the lap (``info["pose_error"]``: xy distance of the weighted-mean
estimate to the truth), the map error at the end (``info["map_error"]``: RMS over mapped
landmarks), the mean of the paper's estimation error potential (``info["eep"]``), the return, and
whether the robot collided. Then the mean per resampler and the mean paired difference against
the first resampler listed.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import grr_env  # noqa: F401  (registers GRRSlam-v0)
from agents.policies import WaypointAutopilot


@dataclass(frozen=True)
class EpisodeScore:
    """What one episode measured."""

    rms_pose_error: float  # [m]
    final_map_error: float  # [m]
    mean_eep: float  # [m]
    episode_return: float
    steps: int
    collided: bool


def run_episode(env: gym.Env[Any, Any], pilot: WaypointAutopilot, seed: int) -> EpisodeScore:
    """One episode of the standard Gymnasium loop, scored from ``info``."""
    obs, info = env.reset(seed=seed)
    pilot.reset()
    sq_errors: list[float] = []
    eeps: list[float] = []
    total = 0.0
    collided = False
    while True:
        action, _ = pilot.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        sq_errors.append(info["pose_error"] ** 2)
        eeps.append(info["eep"])
        collided |= bool(info["collided"])
        if terminated or truncated:
            break
    return EpisodeScore(
        rms_pose_error=math.sqrt(float(np.mean(sq_errors))),
        final_map_error=float(info["map_error"]),
        mean_eep=float(np.mean(eeps)),
        episode_return=total,
        steps=int(info["step"]),
        collided=collided,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description="RSR vs GRR scored in a Gymnasium rollout loop")
    parser.add_argument("--episodes", type=int, default=3, help="laps per resampler")
    parser.add_argument("--resamplers", default="rsr,grr", help="comma-separated scheme names")
    parser.add_argument("--filter", default="fastslam2", help="fastslam1 or fastslam2")
    parser.add_argument("--particles", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0, help="first episode seed")
    args = parser.parse_args()
    resamplers = [r.strip() for r in args.resamplers.split(",") if r.strip()]
    seeds = [args.seed + k for k in range(args.episodes)]

    scores: dict[str, list[EpisodeScore]] = {}
    for name in resamplers:
        env = gym.make("GRRSlam-v0", filter=args.filter, resampler=name, n_particles=args.particles)
        pilot = WaypointAutopilot.from_env(env, pose_source="truth")
        scores[name] = []
        for seed in seeds:
            s = run_episode(env, pilot, seed)
            scores[name].append(s)
            print(
                f"{name:>10s} seed {seed:3d}: RMS pose error {s.rms_pose_error:.3f} m, "
                f"final map error {s.final_map_error:.3f} m, mean EEP {s.mean_eep:.3f}, "
                f"return {s.episode_return:7.2f}, {s.steps} steps"
                + (", COLLIDED" if s.collided else "")
            )
        env.close()

    print(f"\n{args.filter}, {args.particles} particles, {len(seeds)} paired laps")
    base = resamplers[0]
    for name in resamplers:
        pose = np.array([s.rms_pose_error for s in scores[name]])
        feat = np.array([s.final_map_error for s in scores[name]])
        spread = pose.std(ddof=1) if pose.size > 1 else 0.0
        line = (
            f"{name:>10s}: RMS pose error {pose.mean():.3f} +- {spread:.3f} m, "
            f"final map error {feat.mean():.3f} m"
        )
        if name != base:
            d_pose = pose - np.array([s.rms_pose_error for s in scores[base]])
            d_feat = feat - np.array([s.final_map_error for s in scores[base]])
            line += (
                f"; paired difference vs {base}: pose {d_pose.mean():+.3f} m, "
                f"map {d_feat.mean():+.3f} m"
            )
        print(line)
    print("(a handful of laps shows the loop, not a verdict: see `grr-slam compare` for the study)")


if __name__ == "__main__":
    main()
