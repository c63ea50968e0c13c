"""Does the way a position RMSE is computed explain the reference's 3.61 m? (issue 16)

    PYTHONPATH=$PWD .venv/bin/python docs/results/sparse/rmse_definitions.py --seeds 30

``fastslam2`` with the project's defaults on Bailey's ``webmap`` scenario (the ``webmap``
preset, world and ``loop`` route; 100 particles, stratified resampling when ESS < 0.75 N), traces
seeded 1000+ (as ``webmap_bailey_1000_1299``), the same filter seed as the trace. Per trace, three
RMSEs of the weighted-mean position against the truth: over every control step (the project's
figure), over the observation steps only (a harness that logs the estimate after each update),
and per axis (x and y errors as separate numbers, i.e. the first divided by sqrt 2). Prints the
medians over traces and the median ratio of the observation-step RMSE to the every-step one.
"""

from __future__ import annotations

import argparse

import numpy as np

import filters
from grr_env.simulate import preset_config, simulate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=30)
    p.add_argument("--seed-start", type=int, default=1000)
    args = p.parse_args()
    cfg = preset_config("webmap")
    rows = []
    for seed in range(args.seed_start, args.seed_start + args.seeds):
        tr = simulate("webmap", "loop", seed=seed, config=cfg)
        flt = filters.make("fastslam2", resampler="stratified", n_particles=100, seed=seed,
                           resample_threshold=0.75, **tr.filter_params())  # fmt: skip
        flt.reset(tr.initial_pose)
        assert tr.true_poses is not None
        truth = tr.true_poses[1:]
        est = np.empty((len(tr), 3))
        observed = np.zeros(len(tr), dtype=bool)
        for t in range(len(tr)):
            obs = tr.observations(t)
            flt.step(tr.controls[t], obs, float(tr.dt[t]))
            est[t] = flt.belief().pose_mean
            observed[t] = obs.shape[0] > 0
        e2 = (est[:, 0] - truth[:, 0]) ** 2 + (est[:, 1] - truth[:, 1]) ** 2
        rows.append((np.sqrt(e2.mean()), np.sqrt(e2[observed].mean()), np.sqrt(e2.mean() / 2)))
    r = np.asarray(rows)
    print(f"{len(r)} traces (seeds {args.seed_start}+): every step {np.median(r[:, 0]):.2f} m, "
          f"observation steps only {np.median(r[:, 1]):.2f} m, per axis "
          f"{np.median(r[:, 2]):.2f} m; observation-step / every-step RMSE, median ratio "
          f"{np.median(r[:, 1] / r[:, 0]):.3f}")


if __name__ == "__main__":
    main()
