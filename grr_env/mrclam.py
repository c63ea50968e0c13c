"""Compatibility name: the MRCLAM loader lives in :mod:`grr_env.replay.mrclam` (format) and
:mod:`grr_env.replay.noise` (noise constants, Vicon fit)."""

from grr_env.replay.log import interpolate_poses
from grr_env.replay.mrclam import (
    LANDMARK_SUBJECTS,
    N_LANDMARKS,
    ROBOT_SUBJECTS,
    estimate_noise,
    load_mrclam,
    read_log,
    read_map,
)
from grr_env.replay.noise import (
    BEARING_BIAS,
    BEARING_SIGMA,
    DEFAULT_OBS_COV,
    ODOMETRY_OMEGA_BIAS,
    ODOMETRY_OMEGA_PSD,
    ODOMETRY_OMEGA_SIGMA,
    ODOMETRY_V_BIAS,
    ODOMETRY_V_PSD,
    ODOMETRY_V_SIGMA,
    RANGE_BIAS,
    RANGE_SIGMA,
)
from grr_env.replay.tables import read_table

__all__ = [
    "BEARING_BIAS",
    "BEARING_SIGMA",
    "DEFAULT_OBS_COV",
    "LANDMARK_SUBJECTS",
    "N_LANDMARKS",
    "ODOMETRY_OMEGA_BIAS",
    "ODOMETRY_OMEGA_PSD",
    "ODOMETRY_OMEGA_SIGMA",
    "ODOMETRY_V_BIAS",
    "ODOMETRY_V_PSD",
    "ODOMETRY_V_SIGMA",
    "RANGE_BIAS",
    "RANGE_SIGMA",
    "ROBOT_SUBJECTS",
    "estimate_noise",
    "interpolate_poses",
    "load_mrclam",
    "read_log",
    "read_map",
    "read_table",
]
