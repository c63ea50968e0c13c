"""The comparison harness: filters × resamplers × seeds on identical traces, paired statistics.

Python API::

    from grr_env.study import StudyConfig, compare
    res = compare(StudyConfig(runs=10), "results/quick", workers=2)

The ``grr-slam compare`` command (:mod:`grr_env.study.cli`) wraps the same calls. Modules:
:mod:`~grr_env.study.config` (configuration, hash, seeds), :mod:`~grr_env.study.runner` (runs),
:mod:`~grr_env.study.store` (atomic records), :mod:`~grr_env.study.executors` (processes, dask),
:mod:`~grr_env.study.aggregate` (per-run metrics, rows), :mod:`~grr_env.study.stats` (paired
statistics), :mod:`~grr_env.study.report` (summary files), :mod:`~grr_env.study.plots`
(figures), :mod:`~grr_env.study.sweep` (``--sweep``).
"""

from __future__ import annotations

from grr_env.study.aggregate import Analysis, Row, summarize
from grr_env.study.compare import CompareResult, compare
from grr_env.study.config import StudyConfig, run_seeds
from grr_env.study.runner import StudyResult, load_study, run_study

__all__ = [
    "Analysis",
    "CompareResult",
    "Row",
    "StudyConfig",
    "StudyResult",
    "compare",
    "load_study",
    "run_seeds",
    "run_study",
    "summarize",
]
