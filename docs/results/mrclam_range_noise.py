"""Measure whether MRCLAM's range noise depends on range (Dataset 7 against Vicon, an oracle).

Run from the project root: ``python docs/results/mrclam_range_noise.py [DATASET_DIR]``;
writes ``docs/results/mrclam_range_noise.png`` and prints the table.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from grr_env.replay.log import clean_log
from grr_env.replay.mrclam import find_dataset, read_log
from grr_env.replay.noise import range_noise_profile


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else find_dataset()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    print("robot | " + " | ".join(f"{a:.0f}-{a + 1:.0f} m" for a in np.arange(0, 10)))
    for robot in range(1, 6):
        prof = range_noise_profile(clean_log(read_log(root, robot)))
        mid = 0.5 * (prof["edges"][:-1] + prof["edges"][1:])
        axes[0].plot(mid, prof["range_sigma"], "o-", label=f"robot {robot}")
        axes[1].plot(mid, prof["bearing_sigma"], "o-", label=f"robot {robot}")
        cells = [
            "–" if not np.isfinite(s) else f"{s:.3f} ({n:.0f})"
            for s, n in zip(prof["range_sigma"], prof["n"], strict=True)
        ]
        print(f"{robot} | " + " | ".join(cells))
    axes[0].set(xlabel="true range [m]", ylabel="robust σ of range residual [m]",
                title="MRCLAM Dataset 7: range noise vs range")  # fmt: skip
    axes[1].set(xlabel="true range [m]", ylabel="robust σ of bearing residual [rad]",
                title="bearing noise vs range")  # fmt: skip
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(__file__).with_name("mrclam_range_noise.png")
    fig.savefig(out, dpi=110)
    print(f"-> {out}")


if __name__ == "__main__":
    main()
