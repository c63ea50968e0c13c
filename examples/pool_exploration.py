"""Pool several seed sets of ``evaluate_exploration.py`` and score issue 13's goal on the pool.

Forty episodes per world do not separate a policy level with the explorer from a slightly
better or worse one, so the goal is scored on the pooled episodes of several seed sets (each
evaluated by ``examples/evaluate_exploration.py --seed S --out DIR``)::

    .venv/bin/python examples/pool_exploration.py DIR1 DIR2 DIR3 --out docs/results/exploration

Every comparison is paired by episode seed (the sets must not overlap). Rows: landmarks,
collisions, RMS pose error and the RMS pose error over equal driving time (per episode pair, the
first ``K`` steps, ``K`` the shorter episode) on random worlds; landmarks on the paper world;
the random policy; and, where the sets were run with ``--reflex`` or ``--base``, the explorer
with the scripted wall reflex or the run's base controller alone (over equal driving time too,
where the sets recorded it); and, where the sets were run with ``--filter-episodes``, the policy
with GRR against RSR belief.
Differences are :func:`grr_env.study.stats.paired_mean_difference` (mean, bootstrap 95%
interval, Wilcoxon signed-rank p). The goal (issue 13): on random worlds at least greedy's
landmarks, at most its collisions, an RMS pose error at most 1.25x greedy's and, over equal
driving time, at most greedy's; on the paper world at least 0.9x greedy's landmarks.

Writes ``OUT/pooled.md`` and ``OUT/pooled.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate import episode_env_kwargs, unpaired_runs

#: Table titles of the comparators a set may carry (``evaluate_exploration.py --reflex/--base``).
COMPARATORS: dict[str, str] = {
    "reflex": "the explorer + scripted wall reflex",
    "base": "the run's base controller alone",
    "random": "the random policy",
}

#: Comparators whose sets record the equal-time pose error (the random policy's do not: it
#: crashes within about 120 steps, so its "equal time" would be a few metres of driving).
EQUAL_TIME_COMPARATORS: frozenset[str] = frozenset({"reflex", "base"})

#: Where a comparator's rows go in ``pooled.json`` (its name, unless that is a world's key).
RESULT_KEYS: dict[str, str] = {"random": "random_policy"}


def _episodes(doc: dict[str, Any], label: str) -> list[dict[str, Any]]:
    return list(doc["runs"][label]["episodes"])


def _pool(docs: list[dict[str, Any]], label: str) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for d in docs:
        out += _episodes(d, label)
    seeds = [e["seed"] for e in out]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{label}: the seed sets overlap (an episode seed appears twice)")
    return out


def _v(eps: list[dict[str, Any]], metric: str) -> np.ndarray:
    return np.array([float(e[metric]) for e in eps], dtype=np.float64)


def _check_paired(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    if [e["seed"] for e in a] != [e["seed"] for e in b]:
        raise ValueError("the policies' episodes are not paired by seed")


def main() -> None:
    from grr_env.study.stats import paired_mean_difference

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="evaluate_exploration.py --out dirs")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    docs = []
    for d in args.dirs:
        f = d / "results.json"
        if not f.is_file():
            raise SystemExit(f"{f}: not found (run examples/evaluate_exploration.py --out {d})")
        docs.append(json.loads(f.read_text()))
    models = {d["model"]["sha1"] for d in docs if "model" in d}  # recorded since round 15
    if len(models) > 1:
        raise SystemExit(f"the sets evaluated {len(models)} different models "
                         f"({', '.join(sorted(m[:12] for m in models))})")
    for label in ("random/policy", "paper/policy"):
        kws = {json.dumps(episode_env_kwargs(d["runs"][label]["env_kwargs"]), sort_keys=True)
               for d in docs}
        if len(kws) != 1:
            raise SystemExit(f"{label}: the sets were run with different env arguments (models)")
    for d, path in zip(docs, args.dirs, strict=True):
        for label in unpaired_runs(d["runs"]):
            world = label.split("/")[0]
            raise SystemExit(
                f"{path}: {label} and {world}/greedy ran on different env arguments, so their "
                "episodes are not paired; re-run evaluate_exploration.py (before round 15 it ran "
                "models on their training random worlds)"
            )
    for d, path in zip(docs, args.dirs, strict=True):
        if "equal_time_pose_rms" not in d["summary"]["random"]:
            raise SystemExit(f"{path}: no per-episode equal-time errors (re-run "
                             "evaluate_exploration.py, which writes them)")
    comparators = [n for n in COMPARATORS if all(f"random/{n}" in d["runs"] for d in docs)]

    def diff(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
        return paired_mean_difference(a, b).as_dict()

    def fmt(d: dict[str, Any], f: str = ".2f") -> str:
        return (f"{d['diff']:+{f}} [{d['diff_low']:+{f}}, {d['diff_high']:+{f}}], "
                f"p = {d['p']:.2g}")

    res: dict[str, Any] = {"sets": [str(d) for d in args.dirs]}
    lines = [f"Pooled over {', '.join(str(d) for d in args.dirs)} (paired by seed).\n"]
    lines.append("| | policy | greedy | policy − greedy [95% CI], p | goal | met |")
    lines.append("|---|---|---|---|---|---|")
    goals: dict[str, bool] = {}
    for world in ("random", "paper"):
        pol, gr = _pool(docs, f"{world}/policy"), _pool(docs, f"{world}/greedy")
        _check_paired(pol, gr)
        n = len(pol)
        lm = diff(_v(pol, "landmarks"), _v(gr, "landmarks"))
        col = diff(_v(pol, "collided"), _v(gr, "collided"))
        cp, cg = int(_v(pol, "collided").sum()), int(_v(gr, "collided").sum())
        ratio = _v(pol, "landmarks").mean() / _v(gr, "landmarks").mean()
        res[world] = {"episodes": n, "landmarks": lm, "collided": col, "collisions": [cp, cg],
                      "landmark_ratio": ratio}
        if world == "random":
            goals["random landmarks >= greedy"] = lm["diff"] >= 0
            goals["random collisions <= greedy"] = cp <= cg
            lines.append(f"| random worlds ({n}): landmarks | {lm['treatment']:.1f} | "
                         f"{lm['baseline']:.1f} | {fmt(lm)} | ≥ greedy | "
                         f"{'yes' if lm['diff'] >= 0 else 'no'} ({ratio:.3f}×) |")
            lines.append(f"| random worlds: collisions | {cp}/{n} | {cg}/{n} | {fmt(col)} | "
                         f"≤ greedy | {'yes' if cp <= cg else 'no'} |")
            pr = diff(_v(pol, "pose_rms"), _v(gr, "pose_rms"))
            rr = pr["treatment"] / pr["baseline"]
            goals["random pose RMS <= 1.25x greedy"] = rr <= 1.25
            lines.append(f"| random worlds: RMS pose error [m] | {pr['treatment']:.3f} | "
                         f"{pr['baseline']:.3f} | {fmt(pr, '.3f')} | ≤ 1.25× | "
                         f"{'yes' if rr <= 1.25 else 'no'} ({rr:.2f}×) |")
            et_p = np.concatenate([d["summary"]["random"]["equal_time_pose_rms"]["policy"]
                                   for d in docs])
            et_g = np.concatenate([d["summary"]["random"]["equal_time_pose_rms"]["greedy"]
                                   for d in docs])
            et = diff(et_p, et_g)
            goals["random pose RMS, equal time <= greedy"] = et["diff"] <= 0
            lines.append(f"| random worlds: RMS pose error, equal driving time [m] | "
                         f"{et['treatment']:.3f} | {et['baseline']:.3f} | {fmt(et, '.3f')} | "
                         f"≤ greedy | {'yes' if et['diff'] <= 0 else 'no'} |")
            res[world].update({"pose_rms": pr, "equal_time_pose_rms": et})
        else:
            goals["paper landmarks >= 0.9x greedy"] = ratio >= 0.9
            lines.append(f"| paper world ({n}): landmarks | {lm['treatment']:.1f} | "
                         f"{lm['baseline']:.1f} | {fmt(lm)} | ≥ 0.9× | "
                         f"{'yes' if ratio >= 0.9 else 'no'} ({ratio:.3f}×) |")
            lines.append(f"| paper world: collisions | {cp}/{n} | {cg}/{n} | {fmt(col)} | | |")
    res["goals"] = goals
    res["goal_met"] = all(goals.values())
    lines.append(f"\nIssue 13's goal on the pool: **{'met' if res['goal_met'] else 'not met'}**.")
    for name in comparators:
        lines.append(f"\n| {COMPARATORS[name]} | {name} | policy − {name}, p "
                     f"| {name} − greedy, p |")
        lines.append("|---|---|---|---|")
        key = RESULT_KEYS.get(name, name)
        res[key] = {}
        for world in ("random", "paper"):
            pol, gr, alt = (_pool(docs, f"{world}/{p}") for p in ("policy", "greedy", name))
            _check_paired(pol, alt)
            for m in ("landmarks", "collided", "pose_rms"):
                d1 = diff(_v(pol, m), _v(alt, m))
                d2 = diff(_v(alt, m), _v(gr, m))
                f = ".3f" if m == "pose_rms" else ".2f"
                lines.append(f"| {world}: {m} | {d1['baseline']:{f}} | {fmt(d1, f)} | "
                             f"{fmt(d2, f)} |")
                res[key].setdefault(world, {})[m] = {f"policy_vs_{name}": d1,
                                                     f"{name}_vs_greedy": d2}
            res[key][world]["collisions"] = int(_v(alt, "collided").sum())
        if name not in EQUAL_TIME_COMPARATORS:
            continue
        ets = [d["summary"].get(name, {}).get("random", {}).get("equal_time_pose_rms")
               for d in docs]
        lacking = [str(p) for p, e in zip(args.dirs, ets, strict=True) if e is None]
        if lacking:  # recorded since round 17
            lines.append(f"\n({name}: no equal-time errors recorded in {', '.join(lacking)}; "
                         "re-run evaluate_exploration.py for that row)")
        else:
            pair1, pair2 = f"policy_vs_{name}", f"{name}_vs_greedy"
            d1 = diff(*(np.concatenate([e[pair1][k] for e in ets]) for k in ("policy", name)))
            d2 = diff(*(np.concatenate([e[pair2][k] for e in ets]) for k in (name, "greedy")))
            lines.append(f"| random: RMS pose error, equal driving time | {d2['treatment']:.3f} "
                         f"| {fmt(d1, '.3f')} | {fmt(d2, '.3f')} |")
            res[key]["random"]["equal_time_pose_rms"] = {pair1: d1, pair2: d2}
    if all(f"filter/{f}" in d["runs"] for d in docs for f in ("rsr", "grr")):
        grr, rsr = _pool(docs, "filter/grr"), _pool(docs, "filter/rsr")
        _check_paired(grr, rsr)
        lines.append(f"\n| the policy with GRR against RSR belief, random worlds ({len(grr)}) "
                     "| GRR | RSR | GRR − RSR [95% CI], p |")
        lines.append("|---|---|---|---|")
        res["filter"] = {}
        for m in ("landmarks", "collided", "pose_rms"):
            d = diff(_v(grr, m), _v(rsr, m))
            f = ".3f" if m == "pose_rms" else ".2f"
            lines.append(f"| {m} | {d['treatment']:{f}} | {d['baseline']:{f}} | {fmt(d, f)} |")
            res["filter"][m] = d
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pooled.md").write_text(text)
    (args.out / "pooled.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    print(f"wrote {args.out / 'pooled.md'} and {args.out / 'pooled.json'}")


if __name__ == "__main__":
    main()
