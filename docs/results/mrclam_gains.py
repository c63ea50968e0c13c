"""Odometry gains of MRCLAM Dataset 7 against Vicon (an oracle; round 11's check).

Run from the project root: ``python docs/results/mrclam_gains.py [DATASET_DIR]``. Per robot,
over consecutive 1-s windows of the cleaned log
(:func:`grr_env.replay.noise.windowed_velocities`, those of
:func:`~grr_env.replay.noise.fit_vicon`): the least-squares gain of the true forward speed on
the commanded one (through the origin, windows with ``|v| > 0.02`` m/s) and of the true turn
rate on the commanded one (with an offset), and the residual standard deviations before and
after the gain. A gain below 1: the commands overstate the motion. ``docs/results/mrclam.md``
("Odometry gains estimated from the log") reports them beside what the self-calibration found.
"""

from __future__ import annotations

import argparse

import numpy as np

from grr_env.replay.log import Log, clean_log
from grr_env.replay.mrclam import find_dataset, read_log
from grr_env.replay.noise import windowed_velocities

WINDOW_S: float = 1.0


def gains(log: Log, window: float = WINDOW_S) -> dict[str, float]:
    """``v_gain``, ``omega_gain``, ``omega_offset`` [rad/s] and the residual sigmas
    ``v_resid``/``v_resid_gain`` [m/s], ``omega_resid``/``omega_resid_gain`` [rad/s]."""
    cmd, v_true, w_true = windowed_velocities(log, window)
    n = cmd.shape[0]
    moving = np.abs(cmd[:, 0]) > 0.02
    gv = float(np.sum(v_true[moving] * cmd[moving, 0]) / np.sum(cmd[moving, 0] ** 2))
    design = np.column_stack([cmd[:, 1], np.ones(n)])
    (gw, bw), *_ = np.linalg.lstsq(design, w_true, rcond=None)
    return {
        "v_gain": gv,
        "omega_gain": float(gw),
        "omega_offset": float(bw),
        "v_resid": float(np.std(v_true - cmd[:, 0])),
        "v_resid_gain": float(np.std(v_true - gv * cmd[:, 0])),
        "omega_resid": float(np.std(w_true - cmd[:, 1])),
        "omega_resid_gain": float(np.std(w_true - (gw * cmd[:, 1] + bw))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", default=None, help="MRCLAM_Dataset7 directory")
    args = ap.parse_args()
    root = args.dataset or find_dataset()
    for robot in range(1, 6):
        g = gains(clean_log(read_log(root, robot)))
        print(
            f"robot {robot}: v gain {g['v_gain']:.3f} (resid {g['v_resid']:.4f} -> "
            f"{g['v_resid_gain']:.4f} m/s), omega gain {g['omega_gain']:.3f} offset "
            f"{g['omega_offset']:+.4f} rad/s (resid {g['omega_resid']:.4f} -> "
            f"{g['omega_resid_gain']:.4f} rad/s)"
        )


if __name__ == "__main__":
    main()
