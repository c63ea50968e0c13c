"""The whole comparison in one call: run (or resume) a study, summarise it, draw its figures."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from grr_env.study.aggregate import Analysis, Row, summarize
from grr_env.study.config import StudyConfig
from grr_env.study.outputs import claim, lock_out_dir, publish
from grr_env.study.report import write_summary
from grr_env.study.runner import StudyResult, run_study


@dataclass
class CompareResult:
    """What :func:`compare` produced."""

    result: StudyResult
    rows: list[Row]
    summary_csv: Path
    summary_md: Path
    figures: list[str]


def compare(
    config: StudyConfig,
    out_dir: str | Path,
    *,
    analysis: Analysis | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    plots: bool = True,
    overwrite: bool = False,
) -> CompareResult:
    """Run ``config`` into ``out_dir`` (skipping finished runs), then write ``summary.csv``,
    ``summary.md`` and (``plots``) the figures there.

    ``out_dir`` holding another configuration's outputs is refused
    (:class:`grr_env.study.outputs.OutputConflict`, a ``ValueError``) unless ``overwrite``,
    which removes them first; figures of an earlier compare not drawn again are removed
    (:mod:`grr_env.study.outputs`). Another process writing ``out_dir`` at the same time is
    refused (:class:`grr_env.study.outputs.OutputBusy`, a ``ValueError``).

    Example::

        from grr_env.study import StudyConfig, compare
        res = compare(StudyConfig(runs=10), "results/quick", workers=2)
        print(res.summary_md.read_text())
    """
    a = analysis or Analysis()
    config.validate_names()
    with lock_out_dir(out_dir):  # one writer per folder (grr_env.study.outputs)
        claim(out_dir, "compare", config, overwrite=overwrite)
        result = run_study(config, out_dir, workers=workers, scheduler=scheduler, progress=progress)
        rows = summarize(config, result.records, a)
        figures: list[str] = []
        if plots:
            from grr_env.study.plots import study_figures

            figures = study_figures(config, result.records, out_dir, a)
        csv_path, md_path = write_summary(out_dir, config, rows, a, figures)
        publish(out_dir, "compare", config, [csv_path.name, md_path.name, *figures])
    return CompareResult(result, rows, csv_path, md_path, figures)
