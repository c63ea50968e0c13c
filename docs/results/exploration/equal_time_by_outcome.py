"""Where the rounds 6-17 policy's equal-time pose-error excess comes from (issue 13).

    .venv/bin/python docs/results/exploration/equal_time_by_outcome.py \
        --out docs/results/exploration/equal_time_by_outcome.md

Reads the stored evaluations of the policy shipped in rounds 6-17
(``residual_prox_acc02/seeds*/results.json``, the random-world episodes paired with the greedy
explorer; nothing is re-run) and splits the paired equal-time RMS pose error difference (the
policy minus greedy, :func:`agents.evaluate.equal_time_pose_rms`: both over the first ``K``
steps, ``K`` the shorter episode) by how the two episodes on a seed ended: both drove the whole
episode, only one crashed, or both crashed. Each group's share of the pooled mean difference is
``n_group * mean_group / n_all``, so the shares add up to the pooled mean the README's goal row
reports. A crash in this env is almost always an estimation failure (the robot steers by its
estimate), so the split shows whether the excess comes from the policy's driving where both
estimates hold, or from lost estimates.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.evaluate import episode_env_kwargs
from grr_env.study.stats import paired_mean_difference

HERE = Path(__file__).resolve().parent
GROUPS = (
    ((False, False), "both drove the whole episode"),
    ((False, True), "only greedy crashed"),
    ((True, False), "only the policy crashed"),
    ((True, True), "both crashed"),
)


def load(root: Path) -> dict[str, np.ndarray]:
    """Per episode of every ``seeds*`` set under ``root``: the crash flags, the equal-time
    errors [m], landmarks and steps of the policy and greedy (``(E,)`` arrays)."""
    cols: dict[str, list[float]] = {k: [] for k in (
        "p_crash", "g_crash", "p_et", "g_et", "p_lm", "g_lm", "p_steps", "g_steps", "seed")}
    files = sorted(root.glob("seeds*/results.json"))
    if not files:
        raise SystemExit(f"no seeds*/results.json under {root}")
    for f in files:
        d = json.loads(f.read_text())
        et = d["summary"]["random"]["equal_time_pose_rms"]
        pol, gre = d["runs"]["random/policy"]["episodes"], d["runs"]["random/greedy"]["episodes"]
        if [e["seed"] for e in pol] != [e["seed"] for e in gre] or len(et["policy"]) != len(pol):
            raise SystemExit(f"{f}: the policy's and greedy's episodes are not paired")
        if episode_env_kwargs(d["runs"]["random/policy"]["env_kwargs"], True) != \
                episode_env_kwargs(d["runs"]["random/greedy"]["env_kwargs"], True):
            raise SystemExit(f"{f}: the policy and greedy ran on different env arguments (a "
                             "record of the harness before round 15): not paired")
        for i, (p, g) in enumerate(zip(pol, gre, strict=True)):
            cols["p_crash"].append(p["collided"])
            cols["g_crash"].append(g["collided"])
            cols["p_et"].append(et["policy"][i])
            cols["g_et"].append(et["greedy"][i])
            cols["p_lm"].append(p["landmarks"])
            cols["g_lm"].append(g["landmarks"])
            cols["p_steps"].append(p["steps"])
            cols["g_steps"].append(g["steps"])
            cols["seed"].append(p["seed"])
    out = {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}
    if np.unique(out["seed"]).size != out["seed"].size:
        raise SystemExit(f"{root}: an episode seed occurs in two sets")
    return out


def table(d: dict[str, np.ndarray], root: Path) -> str:
    """The Markdown report."""
    n_all = d["seed"].size
    diff = d["p_et"] - d["g_et"]
    allr = paired_mean_difference(d["p_et"], d["g_et"])
    lines = [
        "# The shipped policy's equal-time pose error, split by how the episodes ended",
        "",
        f"{n_all} paired random-world episodes ({len(sorted(root.glob('seeds*')))} seed sets, "
        f"`{root.relative_to(HERE.parents[2]) if root.is_relative_to(HERE.parents[2]) else root}`"
        "); policy - greedy over equal driving time, mean [bootstrap 95% CI]; `python "
        "docs/results/exploration/equal_time_by_outcome.py`.",
        "",
        "| episodes on a seed | n | equal-time difference, mean [95% CI] | median | share of "
        "the pooled mean | landmarks policy / greedy | steps policy / greedy |",
        "|---|---|---|---|---|---|---|",
    ]
    for (pc, gc), label in GROUPS:
        m = (d["p_crash"] == pc) & (d["g_crash"] == gc)
        n = int(m.sum())
        if n == 0:
            lines.append(f"| {label} | 0 | – | – | – | – | – |")
            continue
        r = paired_mean_difference(d["p_et"][m], d["g_et"][m])
        lines.append(
            f"| {label} | {n} | {r.diff:+.3f} [{r.diff_low:+.3f}, {r.diff_high:+.3f}] m | "
            f"{np.median(diff[m]):+.3f} m | {n * r.diff / n_all:+.4f} m | "
            f"{d['p_lm'][m].mean():.1f} / {d['g_lm'][m].mean():.1f} | "
            f"{d['p_steps'][m].mean():.0f} / {d['g_steps'][m].mean():.0f} |"
        )
    lines += [
        f"| all | {n_all} | {allr.diff:+.3f} [{allr.diff_low:+.3f}, {allr.diff_high:+.3f}] m | "
        f"{np.median(diff):+.4f} m | {allr.diff:+.4f} m | {d['p_lm'].mean():.1f} / "
        f"{d['g_lm'].mean():.1f} | {d['p_steps'].mean():.0f} / {d['g_steps'].mean():.0f} |",
        "",
        f"Crashes: policy {int(d['p_crash'].sum())}, greedy {int(d['g_crash'].sum())} of "
        f"{n_all}. Signed-rank p of all pairs: {allr.p:.2g}.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=HERE / "residual_prox_acc02",
                   help="folder of seeds*/results.json evaluations")  # fmt: skip
    p.add_argument("--out", type=Path, default=None, help="write the Markdown report here")
    args = p.parse_args()
    text = table(load(args.root.resolve()), args.root.resolve())
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
