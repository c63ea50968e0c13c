"""Why the learned explorers miss issue 13's whole-episode pose goal: survival, set by set.

Reads every paired seed set on record (``docs/results/exploration/*/seeds*/results.json``;
sets whose random-world runs are not paired with greedy's, :func:`agents.evaluate.unpaired_runs`,
are skipped) and, per record and driver (the learned policy, the scripted wall reflex, a run's
base explorer alone), sets against greedy on the same random-world episodes:

* the crash ratio (driver's crashes / greedy's) and the step ratio (mean episode length /
  greedy's: a crash ends an episode, so this is how much longer the driver keeps driving);
* the whole-episode RMS pose error ratio (mean per-run RMS / greedy's), issue 13's 1.25x goal;
* the share of steps with a position error above 0.5 m is not recorded per episode. The
  script therefore cannot split the excess further; ``equal_time_by_outcome.py`` does that for
  one record.

It then fits ``rms_ratio = a + b * step_ratio`` by least squares over the learned policies on
record before round 18's rule, and shows the later ones against that line.
Usage: ``python docs/results/exploration/survival_vs_pose.py [--out FILE]``.
Deterministic (no randomness); reads only files in the repository.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate import unpaired_runs

HERE = Path(__file__).resolve().parent
DRIVERS = ("policy", "reflex", "base")
#: Records trained after round 18's rule (PREREG.txt, 2026-12-24 09:49 UTC), which used the fit
#: of the records before it: shown against that line, not fitted.
AFTER_RULE = frozenset({"residual_scale025", "residual_scale025_seed4"})


def load_sets(root: Path) -> dict[str, list[dict[str, Any]]]:
    """Record name -> its paired seed sets' ``runs`` dicts (sorted by set), unpaired ones out."""
    out: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(root.glob("*/seeds*/results.json")):
        runs = json.loads(path.read_text())["runs"]
        if "random/greedy" not in runs or "random/policy" not in runs:
            continue
        if any(label.startswith("random/") for label in unpaired_runs(runs)):
            continue
        out.setdefault(path.parent.parent.name, []).append(runs)
    return out


def driver_stats(sets: list[dict[str, Any]], driver: str) -> dict[str, float] | None:
    """Pooled per-episode means over ``sets`` of ``random/{driver}`` against ``random/greedy``
    (paired by seed; ``None`` when no set has the driver)."""
    rows: list[tuple[float, float, float, float, float, float, float, float]] = []
    for runs in sets:
        run = runs.get(f"random/{driver}")
        if run is None:
            continue
        greedy = {e["seed"]: e for e in runs["random/greedy"]["episodes"]}
        for e in run["episodes"]:
            g = greedy[e["seed"]]
            rows.append(
                (
                    float(e["collided"]),
                    float(g["collided"]),
                    float(e["steps"]),
                    float(g["steps"]),
                    float(e["pose_rms"]),
                    float(g["pose_rms"]),
                    float(e["landmarks"]),
                    float(g["landmarks"]),
                )
            )
    if not rows:
        return None
    a = np.asarray(rows)
    m = a.mean(axis=0)
    return {
        "episodes": float(len(a)),
        "crash_ratio": m[0] / m[1],
        "step_ratio": m[2] / m[3],
        "rms_ratio": m[4] / m[5],
        "landmark_ratio": m[6] / m[7],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "survival_vs_pose.md")
    args = ap.parse_args()
    records = load_sets(HERE)
    lines = [
        "# Survival and the whole-episode pose error, record by record",
        "",
        "`python docs/results/exploration/survival_vs_pose.py` (every paired seed set on record,"
        " random worlds; ratios of pooled means against greedy on the same episodes). Issue 13's"
        " goals: crash ratio <= 1, RMS ratio <= 1.25.",
        "",
        "| record | driver | sets | episodes | crash ratio | step ratio | RMS pose error ratio"
        " | landmark ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fit_x: list[float] = []
    fit_y: list[float] = []
    fit_names: list[str] = []
    for name, sets in records.items():
        for driver in DRIVERS:
            s = driver_stats(sets, driver)
            if s is None:
                continue
            n_sets = sum(f"random/{driver}" in r for r in sets)
            lines.append(
                f"| {name} | {driver} | {n_sets} | {s['episodes']:.0f} | {s['crash_ratio']:.2f}"
                f" | {s['step_ratio']:.2f} | {s['rms_ratio']:.2f}x | {s['landmark_ratio']:.2f} |"
            )
            if driver == "policy":
                fit_x.append(s["step_ratio"])
                fit_y.append(s["rms_ratio"])
                fit_names.append(name)
    x, y = np.asarray(fit_x), np.asarray(fit_y)
    before = np.array([n not in AFTER_RULE for n in fit_names])
    b, a = np.polyfit(x[before], y[before], 1)
    resid = y[before] - (a + b * x[before])
    r = float(np.corrcoef(x[before], y[before])[0, 1])
    lines += [
        "",
        f"Least squares over the {int(before.sum())} learned policies on record before round"
        f" 18's rule: RMS ratio = {a:+.2f} + {b:.2f} x step ratio (Pearson r = {r:.2f},"
        f" largest residual {np.abs(resid).max():.3f}). At the 1.25x goal the step ratio is"
        f" {(1.25 - a) / b:.3f}. That is few records, so this is a description, not a law. Among"
        " those residual policies, how much longer a policy keeps driving than greedy sets its"
        " whole-episode pose error. The scripted reflex does not fit: it drives about 1.1x as"
        " long at about 1.4x the error, because it survives lost spells it cannot end. The"
        " slower base does not fit either: it drives 1.07-1.09x as long at 0.96-0.97x the"
        " error, because it is more accurate per unit time.",
    ]
    for n, xi, yi in zip(fit_names, x, y, strict=True):
        if n in AFTER_RULE:
            lines.append(
                f"\n{n} (round 18, after the rule): step ratio {xi:.2f}, RMS ratio {yi:.2f}x,"
                f" {yi - (a + b * xi):+.3f} from the line (the line gives"
                f" {a + b * xi:.2f}x at that step ratio)."
            )
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
