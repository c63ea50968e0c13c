"""``grr-slam compare``: the paper's RSR-vs-GRR study (Table III, Figs. 5–7) and more.

Defaults reproduce the paper's study: the ``paper`` world, one ``lap``, FastSLAM 2.0 with known
association, 50 particles, RSR vs GRR, 50 runs. ``--quick`` runs 10 (unless ``--runs`` is
given). The same command again resumes: finished runs are skipped. Examples::

    grr-slam compare --out results/paper                 # the full study
    grr-slam compare --quick --workers 2 --out results/quick
    grr-slam compare --scheduler tcp://127.0.0.1:8786 --out results/paper
    grr-slam compare --sweep --quick --out results/sweep
    grr-slam compare --association ml --quick --out results/ml      # unknown association
    grr-slam compare --association ml --clutter-rate 1 --p-detect 0.9 --prune --out results/mlc
    grr-slam compare --sim-preset sparse --filters fastslam2,fastslam2_per_step \
        --resample-threshold 0.5 --quick --out results/sparse   # observations at 5 Hz
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from grr_env.cli_types import (
    HelpFormatter,
    name_list,
    non_negative_int,
    positive_float,
    positive_int,
    unit_float,
)

QUICK_RUNS = 10
QUICK_BOOT = 2000


def _finite_float(text: str, lo: float, strict: bool) -> float:
    """A finite number ``> lo`` (``strict``) or ``>= lo``: NaN or inf would switch the failure
    detector off silently (no error is above them)."""
    want = f"a finite number {'>' if strict else '>='} {lo:g}"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
    if not (math.isfinite(v) and (v > lo if strict else v >= lo)):
        raise argparse.ArgumentTypeError(f"expected {want}, got {text}")
    return v


def _non_negative_float(text: str) -> float:
    return _finite_float(text, 0.0, strict=False)


def _factor(text: str) -> float:
    return _finite_float(text, 1.0, strict=True)


def _at_least_two(text: str) -> int:
    v = positive_int(text)
    if v < 2:
        raise argparse.ArgumentTypeError(
            f"expected an integer >= 2 (a mean and its spread), got {v}"
        )
    return v


def _folder(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder path, got an empty string")
    return text


def register(subparsers: Any) -> None:
    """Add the ``compare`` sub-command."""
    p = subparsers.add_parser(
        "compare",
        help="RSR vs GRR (and other resamplers) over seeds: Table III, Figs. 5-7, paired stats",
        description=(__doc__ or "").split("\n\n")[0],
        formatter_class=HelpFormatter,
    )
    g = p.add_argument_group("study")
    g.add_argument("--world", default="paper", help="built-in world name or world JSON path")
    g.add_argument("--route", default="lap", help="route of the world")
    g.add_argument(
        "--filter",
        "--filters",
        dest="filters",
        type=name_list,
        default=("fastslam2",),
        help="filter name(s), comma-separated",
    )
    g.add_argument(
        "--resamplers",
        type=name_list,
        default=("rsr", "grr"),
        help="resampler names, comma-separated; rsr (else the first) is the paired baseline",
    )
    g.add_argument("--particles", type=positive_int, default=50, help="particles N")
    g.add_argument(
        "--runs",
        type=positive_int,
        default=None,
        help="paired runs (seeds; each replays every filter x resampler); default 50, "
        f"--quick {QUICK_RUNS}",
    )
    g.add_argument("--seed", type=non_negative_int, default=0, help="study seed")
    g.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        help="replay at most this many steps per run",
    )
    g.add_argument(
        "--resample-threshold",
        type=unit_float,
        default=None,
        help="resample only when ESS < f N (default: every step, the paper)",
    )
    g.add_argument(
        "--group-fraction",
        type=unit_float,
        default=None,
        help="GRR group fraction (default: GRR's, the paper's 0.2)",
    )
    g.add_argument(
        "--evenness",
        type=unit_float,
        default=None,
        help="GRR evenness threshold (default: GRR's, the paper's 0.3)",
    )
    g.add_argument(
        "--sim-preset",
        default=None,
        metavar="NAME",
        help="simulation preset of grr_env.simulate.SIM_PRESETS: 'sparse' (controls 40 Hz, "
        "observations 5 Hz), 'webmap' (Bailey's simulator; with --world webmap --route loop)",
    )
    g.add_argument(
        "--grr-base",
        default=None,
        metavar="NAME",
        help="scheme drawing GRR's non-reserved slots: rsr (GRR's default, the paper's), "
        "residual, systematic, stratified or multinomial",
    )
    g.add_argument(
        "--motion-noise",
        type=positive_float,
        default=1.0,
        help="scale of the simulated control noise std",
    )
    g.add_argument(
        "--sensor-noise",
        type=positive_float,
        default=1.0,
        help="scale of the simulated observation noise std",
    )
    g.add_argument(
        "--target-weight-cv",
        type=positive_float,
        default=None,
        metavar="CV",
        help="first search the noise scale whose RSR runs have this mean weight CV (the "
        "paper: 0.284) and run the study there (grr_env.study.calibrate)",
    )
    g.add_argument(
        "--calibrate-axis",
        choices=("ratio", "sensor", "motion"),
        default=None,
        help="--target-weight-cv direction: ratio (motion x1/c, sensor xc; the default), "
        "sensor or motion",
    )
    g.add_argument(
        "--calibrate-runs",
        type=_at_least_two,
        default=None,
        help="--target-weight-cv: RSR runs per evaluated scale (default 4)",
    )
    g.add_argument(
        "--association",
        choices=("known", "ml"),
        default="known",
        help="data association: known ids (the paper) or per-particle maximum likelihood "
        "with a sensor that reports no identities",
    )
    g.add_argument(
        "--clutter-rate",
        type=float,
        default=None,
        help="false detections per scan, Poisson, uniform in the sensor footprint "
        "(needs --association ml; default 0)",
    )
    g.add_argument(
        "--p-detect",
        type=unit_float,
        default=None,
        help="probability that a visible landmark is detected (default 1)",
    )
    g.add_argument(
        "--prune",
        action="store_true",
        help="ML association: remove landmarks by negative evidence (the sensor's footprint)",
    )
    g.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_RUNS} runs (unless --runs), {QUICK_BOOT} bootstrap draws",
    )
    g.add_argument(
        "--sweep",
        action="store_true",
        help="sweep GRR group fraction x evenness, motion x sensor noise",
    )
    e = p.add_argument_group("execution and output")
    e.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="local worker processes (default: the core count)",
    )
    e.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="dask.distributed scheduler, e.g. tcp://127.0.0.1:8786",
    )
    e.add_argument(
        "--out",
        type=_folder,
        default=os.path.join("results", "compare"),
        metavar="DIR",
        help="output folder (records, summary, figures)",
    )
    e.add_argument("--no-plots", action="store_true", help="skip the figures")
    e.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the outputs of another configuration in --out (refused otherwise)",
    )
    e.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar (default: a bar on a terminal, else a line per finished tenth)",
    )
    a = p.add_argument_group("analysis (applied when summarising; no re-run needed)")
    a.add_argument(
        "--ancestry-k",
        type=positive_int,
        default=10,
        help="look-back of the unique-ancestor count [steps]",
    )
    a.add_argument(
        "--failure-factor",
        type=_factor,
        default=2.0,
        help="sudden failure: error above this times its trailing median",
    )
    a.add_argument(
        "--failure-window",
        type=positive_float,
        default=5.0,
        help="sudden failure: trailing window [s]",
    )
    a.add_argument(
        "--failure-min-error",
        type=_non_negative_float,
        default=0.1,
        help="sudden failure: error floor [m]",
    )
    a.add_argument(
        "--bootstrap",
        type=positive_int,
        default=None,
        help="bootstrap resamples (default 10000; --quick 2000)",
    )
    p.set_defaults(func=lambda args: run(args, p))


def build_config(args: argparse.Namespace) -> Any:
    """The :class:`StudyConfig` of parsed arguments (``ValueError`` on bad values)."""
    from grr_env.study.config import StudyConfig
    from grr_env.study.sweep import noise_overrides

    runs = args.runs if args.runs is not None else (QUICK_RUNS if args.quick else 50)
    grr: dict[str, Any] = {}
    if args.group_fraction is not None:
        grr["group_fraction"] = args.group_fraction
    if args.evenness is not None:
        grr["evenness"] = args.evenness
    if args.grr_base is not None and args.grr_base != "rsr":  # rsr: the default, same run keys
        grr["base"] = args.grr_base
    if grr and "grr" not in args.resamplers:
        raise ValueError(
            "--group-fraction/--evenness/--grr-base are GRR parameters: add grr to --resamplers"
        )
    sim: dict[str, Any] = {}
    if args.sim_preset is not None:
        from grr_env.simulate import SIM_PRESETS

        if args.sim_preset not in SIM_PRESETS:
            raise ValueError(
                f"unknown --sim-preset {args.sim_preset!r}; valid: {', '.join(SIM_PRESETS)}"
            )
        sim.update(SIM_PRESETS[args.sim_preset])
    if args.clutter_rate is not None:
        if args.association != "ml":
            raise ValueError("--clutter-rate needs --association ml (false detections have no id)")
        if not (args.clutter_rate >= 0 and args.clutter_rate < float("inf")):
            raise ValueError(
                f"--clutter-rate must be a finite number >= 0, got {args.clutter_rate}"
            )
        sim["clutter_rate"] = args.clutter_rate
    if args.p_detect is not None:
        sim["p_detect"] = args.p_detect
    if args.prune and args.association != "ml":
        raise ValueError("--prune applies to --association ml")
    cfg = StudyConfig(
        world=args.world,
        route=args.route,
        filters=args.filters,
        resamplers=args.resamplers,
        particles=args.particles,
        runs=runs,
        seed=args.seed,
        resampler_params={"grr": grr} if grr else {},
        max_steps=args.max_steps,
        resample_threshold=args.resample_threshold,
        sim=sim,
        association=args.association,
        association_params={"prune": True} if args.prune else {},
    )
    if args.motion_noise != 1.0 or args.sensor_noise != 1.0:
        import dataclasses

        cfg = dataclasses.replace(
            cfg, sim=noise_overrides(cfg, args.motion_noise, args.sensor_noise)
        )
    cfg.validate_names()
    return cfg


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Execute ``grr-slam compare``."""
    from grr_env.study.aggregate import Analysis
    from grr_env.study.compare import compare
    from grr_env.study.outputs import lock_out_dir
    from grr_env.study.sweep import run_sweep

    if args.scheduler is not None and args.workers is not None:
        parser.error("--workers and --scheduler exclude each other")
    if args.target_weight_cv is None:
        given = [
            flag
            for flag, value in (
                ("--calibrate-axis", args.calibrate_axis),
                ("--calibrate-runs", args.calibrate_runs),
            )
            if value is not None
        ]
        if given:
            parser.error(f"{'/'.join(given)}: only used with --target-weight-cv")
    if args.bootstrap is not None and args.bootstrap < 100:
        parser.error(f"--bootstrap must be >= 100, got {args.bootstrap}")
    try:
        config = build_config(args)
    except (ValueError, TypeError) as exc:
        parser.error(str(exc))
    n_boot = args.bootstrap or (QUICK_BOOT if args.quick else 10_000)
    analysis = Analysis(
        ancestry_k=args.ancestry_k,
        failure_factor=args.failure_factor,
        failure_window_s=args.failure_window,
        failure_min_error=args.failure_min_error,
        n_boot=n_boot,
    )
    run_kw = {
        "workers": args.workers,
        "scheduler": args.scheduler,
        "progress": args.progress,
        "overwrite": args.overwrite,
    }
    # the whole command (calibration included) is the folder's one writer (outputs.lock_out_dir)
    with lock_out_dir(args.out):
        if args.target_weight_cv is not None:
            from grr_env.study.calibrate import calibrate, calibrated_config

            try:
                cal = calibrate(
                    config, args.target_weight_cv, args.out,
                    axis=args.calibrate_axis or "ratio", runs=args.calibrate_runs or 4,
                    workers=args.workers, scheduler=args.scheduler, progress=args.progress,
                )  # fmt: skip
            except (ValueError, TypeError) as exc:
                parser.error(str(exc))
            print(cal.describe(), file=sys.stdout)
            config = calibrated_config(config, cal)
        if args.sweep:
            rows = run_sweep(config, args.out, analysis, plots=not args.no_plots, **run_kw)
            print(f"sweep: {len(rows)} rows -> {os.path.join(args.out, 'sweep.md')}")
            return 0
        res = compare(config, args.out, analysis=analysis, plots=not args.no_plots, **run_kw)
    print(
        f"compare: {runs_phrase(config, res.result.n_run_now)} -> {res.summary_md}",
        file=sys.stdout,
    )
    _print_headline(res.rows, config)
    return 0


def runs_phrase(config: Any, new: int) -> str:
    """``50 paired runs (100 filter runs, 3 new)``: seeds, replays over filters x resamplers,
    and how many of those were computed now (the rest were on disk)."""
    n = config.n_filter_runs
    if n == config.runs:
        return f"{config.runs} runs ({new} new)"
    paired = "paired " if len(config.resamplers) > 1 else ""
    return f"{config.runs} {paired}runs ({n} filter runs, {new} new)"


def _print_headline(rows: Any, config: Any) -> None:
    base = config.baseline
    for r in rows:
        if r.kind == "paired_difference" and r.metric in ("rms_pose_error", "rms_feature_error"):
            print(
                f"  {r.filter} {r.metric}: {r.resampler} diff {r.mean:+.4f} m "
                f"[{r.ci_low:+.4f}, {r.ci_high:+.4f}], change {r.rel_change * 100:+.1f}%, "
                f"p={r.p_value:.2g} (baseline {base})"
            )
