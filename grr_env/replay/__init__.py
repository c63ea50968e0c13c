"""Real data: recorded robot logs replayed through the filters (``grr-slam replay``).

Modules, by concern:

=========== ===================================================================================
``tables``  strict numeric text tables (``file:line`` errors)
``log``     the format-independent :class:`~grr_env.replay.log.Log`, physical limits, and the
            one path from a log to a :class:`~grr_env.trace.Trace`
``mrclam``  the UTIAS MRCLAM format (Leung et al., IJRR 2011); where the data are found
``csv``     a plain CSV format for any user's log, reader and writer (round trip)
``noise``   noise models: from the log alone (``self``), Vicon fit and constants (oracles)
``robust``  χ² innovation gate and outlier clipping around any filter
``tum``     TUM trajectory files (for ``evo``)
``runner``  :class:`~grr_env.replay.runner.ReplayConfig` and the replay of one robot
``report``  summaries, the combined table over robots, path figures, TUM export
``cli``     the ``grr-slam replay`` sub-command
=========== ===================================================================================
"""

from __future__ import annotations

from grr_env.replay.cli import build_configs, register, run
from grr_env.replay.runner import (
    DEAD_RECKONING,
    ReplayConfig,
    RobotReplay,
    dead_reckoning_record,
    final_pass,
    load_trace,
    parse_robots,
    replay_robot,
    resolve_noise,
    trace_fingerprint,
)

__all__ = [
    "DEAD_RECKONING",
    "ReplayConfig",
    "RobotReplay",
    "build_configs",
    "dead_reckoning_record",
    "final_pass",
    "load_trace",
    "parse_robots",
    "register",
    "replay_robot",
    "resolve_noise",
    "run",
    "trace_fingerprint",
]
