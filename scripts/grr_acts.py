"""How often GRR acts at each point of the regime map (reads the records of grr_env.study.regimes).

    PYTHONPATH=$PWD .venv/bin/python scripts/grr_acts.py > docs/results/regimes/acts.txt

Per point: the share of GRR's resampling steps on which it selected any particle, how many it
selected when it did, and the mean over all resampling steps (the summary's grr_selected).
"""

import json
from pathlib import Path

import numpy as np

from grr_env.study import regimes
from grr_env.study.runner import load_study

root = Path("results/regimes")
for filt in ("fastslam2", "fastslam1"):
    cal = json.loads((root / filt / "calibration" / "calibration.json").read_text())
    noises = [*regimes.FIXED_NOISE, ("calibrated", cal["motion"], cal["sensor"])]
    for thr in regimes.THRESHOLDS:
        for label, m, s in noises:
            for base in regimes.BASES:
                cfg = regimes._study(filt, thr, m, s, base, 20)
                try:
                    res = load_study(cfg, root / filt)
                except FileNotFoundError:
                    continue
                recs = res.runs(filt, "grr")
                sel = np.concatenate([np.asarray(r["grr_selected"]) for r in recs])
                sel = sel[np.isfinite(sel)]
                acts = sel > 0
                when = sel[acts].mean() if acts.any() else 0.0
                print(
                    f"{filt} {regimes._resampling(thr)} {label} {base}: GRR acts on "
                    f"{acts.mean() * 100:.1f}% of resampling steps, {when:.1f} selected when it "
                    f"acts, mean {sel.mean():.2f}"
                )
