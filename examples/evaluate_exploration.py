"""Evaluate a trained exploration policy against the greedy explorer and the random policy.

Run from the project root (the shipped policy by default)::

    .venv/bin/python examples/evaluate_exploration.py --workers 2 --reflex
    .venv/bin/python examples/evaluate_exploration.py --workers 2 --reflex --seed 14000
    .venv/bin/python examples/evaluate_exploration.py --model runs/x --random-episodes 20
    .venv/bin/python examples/evaluate_exploration.py --seed 15000 --out /tmp/seeds15000

Forty episodes do not separate a policy that is level with the explorer from one slightly better
or worse (the paired spread is about 8 landmarks per episode): the README pools several sets
(``examples/pool_exploration.py``); sets 1000+ to 30000+ are in ``docs/results/exploration/``.

What it runs, all with the model's own env settings (filter, resampler, particles, reward) and
episode seeds ``seed, seed + 1, ...`` (default 31000, the first set no evaluation has used; any
seed below 100,000 is outside training, whose envs are seeded once and then run on, and
validation, seeds 100,000+):

1. the policy, greedy and random on random worlds (``--random-episodes``) and on the paper world
   (``--paper-episodes``), paired by seed (same world, same start, same noise stream);
2. the policy with RSR and with GRR belief on random worlds (``--filter-episodes``);
3. with ``--reflex``, the explorer with the scripted wall reflex; with ``--base``, a residual
   run's base controller alone (its residual set to zero, :func:`agents.evaluate.base_policy`),
   on the same episodes: policy − comparator and comparator − greedy, over equal driving time
   too.

Greedy and random read the ``belief`` observation (they need world coordinates), the policy its
own (``egocentric``); the rewards are the same for all (the env's, without training-only shaping
terms). Random worlds are always the env's default ones (a training ``config["random_world"]``
is dropped), so every model is compared on the same worlds. Paired differences are
:func:`grr_env.study.stats.paired_mean_difference` (mean difference, bootstrap 95% interval,
Wilcoxon signed-rank p). The RMS pose error is also compared over equal driving time (the first
``K`` steps, ``K`` the shorter episode of the pair; :func:`agents.evaluate.equal_time_pose_rms`).

Writes ``OUT/results.json`` and ``OUT/results.md`` (the tables; ``OUT`` defaults to
``docs/results/exploration/seeds<seed>``). Every evaluation is cached in
``--cache``, one file each, keyed by the policy (a baseline's name and behaviour version, a
model's file contents, a base's run settings, the ``train`` section of its ``config.json``, and
the explorer's behaviour version), the env arguments, episodes and seed; greedy, random and the
reflex do not depend on the model, so ``--only-baselines`` fills the cache while a model
trains.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

MODEL = Path("agents/pretrained/exploration")

#: Behaviour version of each cached baseline, part of its cache key: bump it when the baseline's
#: code changes what it does (the reflex's 2: direction of travel and the sin turning radius).
BASELINE_VERSIONS: dict[str, int] = {"greedy": 1, "random": 1, "reflex": 2}

#: Part of the cache key of every random-world run of a model or the reflex. 2 (round 15): they
#: run on exactly their greedy pair's worlds. Before, the model's training
#: ``config["random_world"]`` (mirrored worlds) survived the merge of env arguments
#: (:func:`agents.evaluate.with_env_kwargs`), so those runs met other worlds and other noise
#: than greedy's on every episode; their cache files are not reused.
PAIRING_VERSION = 2

#: (metric, label, format) rows of the tables.
ROWS: tuple[tuple[str, str, str], ...] = (
    ("landmarks", "landmarks discovered", ".1f"),
    ("collided", "collision rate", ".2f"),
    ("pose_rms", "RMS pose error [m]", ".3f"),
    ("map_error", "final map error [m]", ".3f"),
    ("steps", "steps", ".0f"),
    ("ret", "return", ".1f"),
)


def _job(args: tuple[str, str, str, int, int, str | None]) -> dict[str, Any]:
    """One evaluation in a worker: ``(label, policy, world, episodes, seed, resampler)``."""
    import torch

    torch.set_num_threads(1)
    from agents.evaluate import (
        base_policy,
        baseline_env_kwargs,
        comparison_env_kwargs,
        evaluate,
        model_policy,
        resolve_policy,
        with_env_kwargs,
    )

    label, policy, world, episodes, seed, resampler = args
    t0 = time.perf_counter()
    baseline = policy in ("greedy", "random", "reflex")
    if policy == "reflex":  # the explorer + a scripted wall reflex on the proximity ring
        from agents.reflex import reflex_policy

        spec = reflex_policy(_model_env_kwargs(MODEL_PATH[0]))
        own = spec.env_kwargs
    elif policy == "base":  # the model's base controller alone (a zero residual)
        spec = base_policy(MODEL_PATH[0])
        own = spec.env_kwargs
    elif baseline:
        spec = resolve_policy(policy)
        own = _model_env_kwargs(MODEL_PATH[0])
    else:
        spec = model_policy(policy)
        own = spec.env_kwargs
    # Random worlds are the env's default ones, whatever the training distribution was (a model
    # may train on mirrored or wider worlds, ``config["random_world"]``): one table for all
    # models, and every policy on exactly the worlds (and noise) of its greedy pair.
    kw = comparison_env_kwargs(json.loads(json.dumps(own)), world)
    if policy in ("greedy", "random"):  # the same env and rewards, the belief observation
        kw = baseline_env_kwargs(kw)
    if resampler is not None:
        kw["resampler"] = resampler
    spec = with_env_kwargs(spec, kw)  # replaced, not merged: a dropped key stays dropped
    key = {"policy": policy, "env_kwargs": kw, "episodes": episodes, "seed": seed,
           "version": BASELINE_VERSIONS.get(policy)}
    if world == "random" and policy not in ("greedy", "random"):
        key["pairing"] = PAIRING_VERSION
    if policy == "base":  # the explorer with the run's settings: its train config, not weights
        key["policy"] = "base of " + _train_digest(MODEL_PATH[0])
        key["version"] = BASELINE_VERSIONS["greedy"]
    elif not baseline:  # a model is keyed by its files' contents, not by where it lies
        key["policy"] = "model " + _model_digest(policy)
    digest = hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    name = f"{label.replace('/', '_')}_{seed}_{episodes}_{digest[:12]}.json"
    cache = CACHE_DIR[0] / name  # one file per evaluation
    if cache.is_file():
        doc = json.loads(cache.read_text())
        if doc.get("key") == key:  # the same policy, env, episodes and seed: reuse it
            return dict(doc["result"])
    rep = evaluate(spec, episodes, seed)
    if rep.env_kwargs != kw:  # the pairing depends on it: never report a mismatched run
        raise RuntimeError(f"{label}: evaluated on {rep.env_kwargs}, expected {kw}")
    result = {
        "label": label,
        "episodes": [e.as_dict() for e in rep.episodes],
        "pose_errors": [list(e.pose_errors) for e in rep.episodes],
        "env_kwargs": rep.env_kwargs,
        "seconds": time.perf_counter() - t0,
    }
    # written whole, then renamed: an interrupted run leaves no half file
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".part")
    tmp.write_text(json.dumps({"key": key, "result": result}, default=str))
    tmp.replace(cache)
    return result


def _model_digest(model: str) -> str:
    """SHA-1 of a run directory's ``model.zip`` and ``config.json`` (or of a model file)."""
    p = Path(model)
    files = [p / "model.zip", p / "config.json"] if p.is_dir() else [p]
    h = hashlib.sha1()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


def _train_digest(model: str) -> str:
    """SHA-1 of the ``train`` section of a run's ``config.json`` (its settings, without the
    training record: time, status, versions)."""
    doc = json.loads((Path(model) / "config.json").read_text())
    return hashlib.sha1(json.dumps(doc["train"], sort_keys=True).encode()).hexdigest()


def _model_env_kwargs(model: str) -> dict[str, Any]:
    """The env arguments of the run in ``model`` (from its ``config.json``; no model needed)."""
    from agents.train import CONFIG_FILE, TrainConfig

    doc = json.loads((Path(model) / CONFIG_FILE).read_text())
    return TrainConfig.from_dict(doc["train"]).resolved_env_kwargs()


MODEL_PATH: list[str] = [str(MODEL)]
CACHE_DIR: list[Path] = [Path("runs/eval_cache")]


def _init(model: str, cache: str) -> None:
    MODEL_PATH[0] = model
    CACHE_DIR[0] = Path(cache)


def _values(res: dict[str, Any], metric: str) -> np.ndarray:
    return np.array([float(e[metric]) for e in res["episodes"]], dtype=np.float64)


def _equal_time(a: dict[str, Any], b: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ra, rb, ks = [], [], []
    for ea, eb in zip(a["pose_errors"], b["pose_errors"], strict=True):
        k = min(len(ea), len(eb))
        ra.append(math.sqrt(float(np.mean(np.square(ea[:k])))))
        rb.append(math.sqrt(float(np.mean(np.square(eb[:k])))))
        ks.append(k)
    return np.array(ra), np.array(rb), np.array(ks)


def _mean_ci(v: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """Mean and its 95% bootstrap percentile interval (finite values)."""
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    boots = rng.choice(v, size=(5000, v.size), replace=True).mean(axis=1)
    return float(v.mean()), float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))


def _table(world: str, res: dict[str, dict[str, Any]], lines: list[str]) -> dict[str, Any]:
    from grr_env.study.stats import paired_mean_difference

    pol, gr, rnd = res["policy"], res["greedy"], res["random"]
    n = len(pol["episodes"])
    lines.append(f"\n### {world} world, {n} paired episodes (seeds "
                 f"{pol['episodes'][0]['seed']}-{pol['episodes'][-1]['seed']})\n")
    lines.append("| metric | policy | greedy | random | policy − greedy [95% CI], p "
                 "| policy − random [95% CI], p |")
    lines.append("|---|---|---|---|---|---|")
    out: dict[str, Any] = {}
    for m, label, fmt in ROWS:
        cells = []
        for r in (pol, gr, rnd):
            mean, lo, hi = _mean_ci(_values(r, m))
            cells.append(f"{mean:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]")
        diffs = []
        for other in (gr, rnd):
            d = paired_mean_difference(_values(pol, m), _values(other, m))
            diffs.append(f"{d.diff:+{fmt}} [{d.diff_low:+{fmt}}, {d.diff_high:+{fmt}}], "
                         f"p = {d.p:.2g}")
            out.setdefault(m, {})["vs_" + ("greedy" if other is gr else "random")] = d.as_dict()
        lines.append(f"| {label} | " + " | ".join(cells + diffs) + " |")
    ra, rb, ks = _equal_time(pol, gr)
    d = paired_mean_difference(ra, rb)
    lines.append(
        f"| RMS pose error, equal driving time [m] | {d.treatment:.3f} | {d.baseline:.3f} | "
        f"| {d.diff:+.3f} [{d.diff_low:+.3f}, {d.diff_high:+.3f}], p = {d.p:.2g} "
        f"(K = {ks.mean():.0f} steps on average) | |"
    )
    out["equal_time_pose_rms_vs_greedy"] = d.as_dict()
    out["equal_time_pose_rms"] = {"policy": ra.tolist(), "greedy": rb.tolist()}  # for pooling
    col = [int(sum(e["collided"] for e in r["episodes"])) for r in (pol, gr, rnd)]
    lines.append(f"\nCollisions: policy {col[0]}/{n}, greedy {col[1]}/{n}, random {col[2]}/{n}.")
    g_lm = _values(gr, "landmarks").mean()
    p_lm = _values(pol, "landmarks").mean()
    lines.append(f"Policy landmarks / greedy landmarks: {p_lm / g_lm:.3f}.")
    out["collisions"] = col
    out["landmark_ratio"] = p_lm / g_lm
    return out


#: The comparators a run can be set beside (``--reflex``, ``--base``): label and table title.
COMPARATORS: dict[str, str] = {
    "reflex": "The explorer with the scripted wall reflex (`agents/reflex.py`)",
    "base": "The run's base controller alone (its residual set to zero: what the learned "
            "residual adds)",
}


def _comparator_table(done: dict[str, dict[str, Any]], name: str,
                      lines: list[str]) -> dict[str, Any]:
    """Comparator ``name`` (:data:`COMPARATORS`) against the policy and the plain explorer,
    with the random-world equal-time pose errors of both pairs (kept for pooling)."""
    from grr_env.study.stats import paired_mean_difference

    out: dict[str, Any] = {}
    lines.append(f"\n### {COMPARATORS[name]}\n")
    lines.append(f"| world | metric | {name} | policy − {name} [95% CI], p "
                 f"| {name} − greedy [95% CI], p |")
    lines.append("|---|---|---|---|---|")
    for world in ("random", "paper"):
        alt, pol, gr = (done[f"{world}/{p}"] for p in (name, "policy", "greedy"))
        for m, label, fmt in ROWS[:3]:
            d1 = paired_mean_difference(_values(pol, m), _values(alt, m))
            d2 = paired_mean_difference(_values(alt, m), _values(gr, m))
            lines.append(
                f"| {world} | {label} | {_values(alt, m).mean():{fmt}} | "
                f"{d1.diff:+{fmt}} [{d1.diff_low:+{fmt}}, {d1.diff_high:+{fmt}}], p = {d1.p:.2g} | "
                f"{d2.diff:+{fmt}} [{d2.diff_low:+{fmt}}, {d2.diff_high:+{fmt}}], p = {d2.p:.2g} |"
            )
            out.setdefault(world, {})[m] = {f"policy_vs_{name}": d1.as_dict(),
                                            f"{name}_vs_greedy": d2.as_dict()}
        out[world]["collisions"] = int(sum(e["collided"] for e in alt["episodes"]))
    alt, pol, gr = (done[f"random/{p}"] for p in (name, "policy", "greedy"))
    pa, ap, _ = _equal_time(pol, alt)
    ag, ga, _ = _equal_time(alt, gr)
    d1, d2 = paired_mean_difference(pa, ap), paired_mean_difference(ag, ga)
    lines.append(
        f"| random | RMS pose error, equal driving time [m] | {d2.treatment:.3f} | "
        f"{d1.diff:+.3f} [{d1.diff_low:+.3f}, {d1.diff_high:+.3f}], p = {d1.p:.2g} | "
        f"{d2.diff:+.3f} [{d2.diff_low:+.3f}, {d2.diff_high:+.3f}], p = {d2.p:.2g} |"
    )
    out["random"]["equal_time_pose_rms"] = {
        f"policy_vs_{name}": {"policy": pa.tolist(), name: ap.tolist()},
        f"{name}_vs_greedy": {name: ag.tolist(), "greedy": ga.tolist()},
    }
    return out


def _check_pairs(done: dict[str, dict[str, Any]]) -> None:
    """Every run of a world met greedy's episodes (its env arguments but for the observation),
    cached results included; ``SystemExit`` naming the runs otherwise."""
    from agents.evaluate import unpaired_runs

    bad = unpaired_runs(done)
    if bad:
        raise SystemExit(f"{', '.join(bad)}: not run on greedy's episodes")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=str(MODEL))
    ap.add_argument("--random-episodes", type=int, default=40)
    ap.add_argument("--paper-episodes", type=int, default=10)
    ap.add_argument("--filter-episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=31000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None,
                    help="output directory (default docs/results/exploration/seeds<seed>)")
    ap.add_argument("--cache", default="runs/eval_cache",
                    help="baseline results are cached here (they do not depend on the model)")
    ap.add_argument("--only-baselines", action="store_true",
                    help="run (and cache) the baseline evaluations only")
    ap.add_argument("--base", action="store_true",
                    help="also evaluate a residual run's base controller alone (a zero "
                         "residual on the run's wrapper: agents.evaluate.base_policy)")
    ap.add_argument("--reflex", action="store_true",
                    help="also evaluate the explorer with the scripted wall reflex on the "
                         "proximity ring (agents/reflex.py), the baseline of a policy that "
                         "reads the ring")
    args = ap.parse_args()
    if args.out is None:
        args.out = Path("docs/results/exploration") / f"seeds{args.seed}"

    m = args.model
    jobs: list[tuple[str, str, str, int, int, str | None]] = [
        ("random/policy", m, "random", args.random_episodes, args.seed, None),
        ("random/greedy", "greedy", "random", args.random_episodes, args.seed, None),
        ("random/random", "random", "random", args.random_episodes, args.seed, None),
        ("paper/policy", m, "paper", args.paper_episodes, args.seed, None),
        ("paper/greedy", "greedy", "paper", args.paper_episodes, args.seed, None),
        ("paper/random", "random", "paper", args.paper_episodes, args.seed, None),
    ]
    if args.filter_episodes:
        jobs += [
            ("filter/rsr", m, "random", args.filter_episodes, args.seed, "rsr"),
            ("filter/grr", m, "random", args.filter_episodes, args.seed, "grr"),
        ]
    if args.reflex:
        jobs += [
            ("random/reflex", "reflex", "random", args.random_episodes, args.seed, None),
            ("paper/reflex", "reflex", "paper", args.paper_episodes, args.seed, None),
        ]
    if args.base:
        jobs += [
            ("random/base", "base", "random", args.random_episodes, args.seed, None),
            ("paper/base", "base", "paper", args.paper_episodes, args.seed, None),
        ]
    if args.only_baselines:
        jobs = [j for j in jobs if j[1] in ("greedy", "random", "reflex")]
    elif args.base:
        from agents.evaluate import base_policy

        base_policy(m)  # a run without a base controller fails here, before any job
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(m, args.cache)) as pool:
        done = {r["label"]: r for r in pool.map(_job, jobs)}
    wall = time.perf_counter() - t0
    _check_pairs(done)
    if args.only_baselines:
        print(f"cached {', '.join(done)} in {args.cache} ({wall:.0f} s)")
        return

    timing = ", ".join(f"{k} {v['seconds']:.0f} s" for k, v in done.items())
    lines = [f"Model `{m}`; evaluated in {wall:.0f} s with {args.workers} workers ({timing})."]
    summary: dict[str, Any] = {}
    for world in ("random", "paper"):
        res = {p: done[f"{world}/{p}"] for p in ("policy", "greedy", "random")}
        summary[world] = _table(world, res, lines)
    for name in COMPARATORS:
        if f"random/{name}" in done:
            summary[name] = _comparator_table(done, name, lines)
    if args.filter_episodes:
        from grr_env.study.stats import paired_mean_difference

        a, b = done["filter/grr"], done["filter/rsr"]
        n = len(a["episodes"])
        lines.append(f"\n### The policy with GRR vs RSR belief, random worlds, {n} paired "
                     "episodes\n")
        lines.append("| metric | GRR | RSR | GRR − RSR [95% CI], p |")
        lines.append("|---|---|---|---|")
        summary["filter"] = {}
        for mm, label, fmt in ROWS:
            d = paired_mean_difference(_values(a, mm), _values(b, mm))
            lines.append(f"| {label} | {d.treatment:{fmt}} | {d.baseline:{fmt}} | "
                         f"{d.diff:+{fmt}} [{d.diff_low:+{fmt}}, {d.diff_high:+{fmt}}], "
                         f"p = {d.p:.2g} |")
            summary["filter"][mm] = d.as_dict()
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.md").write_text(text)
    runs = {k: {kk: vv for kk, vv in v.items() if kk != "pose_errors"} for k, v in done.items()}
    (args.out / "results.json").write_text(  # without the per-step errors (megabytes)
        json.dumps({"model": {"path": m, "sha1": _model_digest(m)}, "summary": summary,
                    "runs": runs}, indent=1, default=str) + "\n"
    )
    print(f"wrote {args.out / 'results.md'} and {args.out / 'results.json'}")


if __name__ == "__main__":
    main()
