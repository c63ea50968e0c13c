"""``grr-slam replay``: the command line of :mod:`grr_env.replay`.

Exit status: 0; 2 for bad input (a one-line message); 3 when every run of some robot (and
filter + resampler) diverged — each diverged run is also named on stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from grr_env.cli_types import (
    name_list,
    non_negative_int,
    positive_float,
    positive_int,
    unit_float,
)
from grr_env.replay.log import DEFAULT_ASSIGNMENT, OBS_ASSIGNMENTS, Limits
from grr_env.replay.noise import NOISE_MODES, RANGE_MODELS
from grr_env.replay.report import _q, combined_csv, combined_markdown, combined_rows
from grr_env.replay.runner import FORMATS, ReplayConfig, RobotReplay, parse_robots, replay_robot
from grr_env.study.aggregate import Analysis
from grr_env.study.store import atomic_write_text

#: Exit status when every run of a robot diverged.
EXIT_ALL_DIVERGED: int = 3


def _probability(text: str) -> float:
    try:
        p = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a probability in (0, 1), got {text!r}"
        ) from None
    if not 0.0 < p < 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability in (0, 1), got {text!r}")
    return p


def register(subparsers: Any) -> None:
    """Add the ``replay`` sub-command to the ``grr-slam`` parser."""
    from grr_env.replay.mrclam import DATA_ENV, DEFAULT_DATA_ROOT

    p = subparsers.add_parser(
        "replay",
        help="RSR vs GRR (and others) over a recorded log (MRCLAM or plain CSV)",
        description=(
            "Replay the filters over a recorded log, several filter seeds per resampler, scored "
            "against its ground truth with the comparison harness's metrics and paired "
            "statistics; resumable. The noise model is estimated from the log alone by default "
            "(--noise self). Example: grr-slam replay --robot all --runs 10 --downsample 10 "
            "--out results/mrclam (MRCLAM Dataset 7 from --dataset, else $"
            f"{DATA_ENV}/MRCLAM_Dataset7, else {DEFAULT_DATA_ROOT}/MRCLAM_Dataset7)"
        ),
    )
    p.add_argument(
        "--dataset",
        default=None,
        metavar="DIR",
        help=f"log directory (MRCLAM dataset, or a folder of CSV files); default: "
        f"${DATA_ENV}/MRCLAM_Dataset7, else {DEFAULT_DATA_ROOT}/MRCLAM_Dataset7",
    )
    p.add_argument("dir", nargs="?", default=None, metavar="DIR",
                   help="the log directory, as an alternative to --dataset")  # fmt: skip
    p.add_argument("--format", choices=FORMATS, default="mrclam",
                   help="log format (default mrclam; csv: see grr_env.replay.csv)")  # fmt: skip
    p.add_argument(
        "--robot", default="1",
        help="MRCLAM robot number 1-5, a range (1-5), a list (1,3) or 'all' (default 1)",
    )  # fmt: skip
    p.add_argument(
        "--resamplers", type=name_list, default=("rsr", "grr"),
        help="resampler names, comma-separated; rsr (else the first) is the paired baseline "
        "(default rsr,grr)",
    )  # fmt: skip
    p.add_argument("--filter", "--filters", dest="filters", type=name_list,
                   default=("fastslam2",), help="filter name(s), comma-separated "
                   "(default fastslam2)")  # fmt: skip
    p.add_argument("--particles", type=positive_int, default=50, help="particles N (default 50)")
    p.add_argument(
        "--resample-threshold", type=unit_float, default=None, metavar="F",
        help="resample only when ESS < F N (default: every step, the paper's setting; "
        "docs/results/mrclam.md measures 0.5)",
    )  # fmt: skip
    p.add_argument("--runs", type=positive_int, default=10,
                   help="filter seeds per resampler (default 10)")  # fmt: skip
    p.add_argument("--seed", type=non_negative_int, default=0, help="study seed (default 0)")
    p.add_argument(
        "--downsample", type=positive_int, default=1,
        help="odometry intervals per filter step (default 1; MRCLAM logs at ~67 Hz, "
        "docs/results/mrclam.md uses 10)",
    )  # fmt: skip
    p.add_argument(
        "--assign", choices=OBS_ASSIGNMENTS, default=DEFAULT_ASSIGNMENT,
        help="exact: cut the steps at the sighting times, so each sighting is fused at its own "
        f"time (default {DEFAULT_ASSIGNMENT}); interval / nearest: attach it to the step "
        "containing it / ending nearest to it (up to one step late)",
    )  # fmt: skip
    p.add_argument("--t-start", type=float, default=None,
                   help="window start [s] from the log start (default: the start)")  # fmt: skip
    p.add_argument("--t-end", type=positive_float, default=None,
                   help="window end [s] from the log start (default: the end)")  # fmt: skip
    p.add_argument(
        "--noise", choices=NOISE_MODES, default="self",
        help="self: estimated from the log alone (default); vicon: fitted to the replayed "
        "robot's ground truth (oracle); default: the Dataset 7 robot 1 constants (oracle)",
    )  # fmt: skip
    p.add_argument(
        "--range-noise",
        choices=RANGE_MODELS,
        default="proportional",
        help="with --noise self: range sigma proportional to the range (default) or constant",
    )
    p.add_argument("--calib-steps", type=positive_int, default=1500,
                   help="steps of the log the self-calibration uses (default 1500)")  # fmt: skip
    p.add_argument(
        "--gate",
        type=_probability,
        default=None,
        metavar="P",
        help="χ² innovation gate of probability P, e.g. 0.999 (default off)",
    )
    p.add_argument(
        "--outlier-inflation",
        action="store_true",
        help="with --gate: clip outliers onto the gate, not drop them",
    )
    lim = Limits()
    p.add_argument("--max-speed", type=positive_float, default=lim.max_speed,
                   help=f"odometry |v| limit [m/s] (default {lim.max_speed:g})")  # fmt: skip
    p.add_argument(
        "--max-turn-rate",
        type=positive_float,
        default=lim.max_turn_rate,
        help=f"odometry |omega| limit [rad/s] (default {lim.max_turn_rate:g})",
    )
    p.add_argument("--max-range", type=positive_float, default=lim.max_range,
                   help=f"sighting range limit [m] (default {lim.max_range:g})")  # fmt: skip
    p.add_argument("--arena-margin", type=positive_float, default=lim.arena_margin,
                   help="ground truth this far [m] outside the landmarks' box is rejected "
                   f"(default {lim.arena_margin:g})")  # fmt: skip
    p.add_argument("--strict", action="store_true",
                   help="an impossible row is an error instead of being rejected")  # fmt: skip
    p.add_argument("--workers", type=positive_int, default=1,
                   help="local worker processes (default 1)")  # fmt: skip
    p.add_argument("--out", default="results/replay", metavar="DIR",
                   help="output folder, resumable (default results/replay)")  # fmt: skip
    p.add_argument("--tum", action="store_true", help="export trajectories in TUM format")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--bootstrap", type=positive_int, default=10_000,
                   help="bootstrap resamples, >= 100 (default 10000)")  # fmt: skip
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: only on a terminal)")  # fmt: skip
    p.set_defaults(func=lambda args: run(args, p))


def dataset_dir(args: argparse.Namespace) -> Path:
    """The log directory: ``--dataset``, the positional ``DIR``, else (MRCLAM) the default."""
    from grr_env.replay.mrclam import find_dataset

    given = args.dataset or args.dir
    if given:
        return Path(given)
    if args.format != "mrclam":
        raise ValueError("--format csv needs the log directory (DIR or --dataset)")
    return find_dataset()


def build_configs(args: argparse.Namespace) -> list[ReplayConfig]:
    """One :class:`ReplayConfig` per requested robot (``ValueError`` / ``FileNotFoundError``
    naming the problem)."""
    dataset = dataset_dir(args)
    if not dataset.is_dir():
        raise FileNotFoundError(f"no such dataset directory: {dataset}")
    if args.format == "mrclam":
        robots = parse_robots(args.robot)
        for robot in robots:
            odo = dataset / f"Robot{robot}_Odometry.dat"
            if not odo.is_file():
                raise FileNotFoundError(f"robot {robot}: no {odo.name} in {dataset}")
    else:
        robots = (1,)
    if args.t_start is not None and not math.isfinite(args.t_start):
        raise ValueError(f"--t-start must be a finite number of seconds, got {args.t_start}")
    configs = [
        ReplayConfig(
            filters=args.filters,
            resamplers=args.resamplers,
            particles=args.particles,
            resample_threshold=args.resample_threshold,
            runs=args.runs,
            seed=args.seed,
            dataset=str(dataset.resolve()),
            format=args.format,
            robot=robot,
            downsample=args.downsample,
            assign=args.assign,
            t_start=args.t_start,
            t_end=args.t_end,
            noise=args.noise,
            calib_steps=args.calib_steps,
            range_noise=args.range_noise,
            gate=args.gate,
            outlier_inflation=args.outlier_inflation,
            max_speed=args.max_speed,
            max_turn_rate=args.max_turn_rate,
            max_range=args.max_range,
            arena_margin=args.arena_margin,
            strict=args.strict,
        )
        for robot in robots
    ]
    for cfg in configs:
        cfg.validate_names()
    return configs


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Execute ``grr-slam replay``."""
    if args.bootstrap < 100:
        parser.error(f"--bootstrap must be >= 100, got {args.bootstrap}")
    try:
        configs = build_configs(args)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        parser.error(str(exc))
    analysis = Analysis(n_boot=args.bootstrap)
    out = Path(args.out)
    multi = len(configs) > 1
    replays = []
    code = 0
    for cfg in configs:
        robot_dir = out / f"robot{cfg.robot}" if multi else out
        rr = replay_robot(
            cfg, robot_dir, analysis=analysis, workers=args.workers, progress=args.progress,
            plots=not args.no_plots, tum=args.tum,
        )  # fmt: skip
        replays.append(rr)
        _print_robot(rr)
        if rr.all_diverged:
            code = EXIT_ALL_DIVERGED
    if multi:
        rows = combined_rows(replays, n_boot=args.bootstrap)
        command = "grr-slam " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["replay"] else ""
        atomic_write_text(out / "summary.csv", combined_csv(rows))
        atomic_write_text(out / "summary.md", combined_markdown(replays, rows, command))
        print(f"replay: {len(replays)} robots -> {out / 'summary.md'}")
    return code


def _print_robot(rr: RobotReplay) -> None:
    total = sum(len(v) for v in rr.result.records.values())
    cfg = rr.config
    print(f"replay {cfg.label}: {total} runs ({rr.result.n_run_now} new) -> {rr.summary_md}")
    m = rr.trace.meta
    if m.get("rejected_total"):
        print(f"replay {cfg.label}: {m['rejected_total']} physically impossible rows rejected "
              f"(first: {m['rejected_rows'][0]})", file=sys.stderr)  # fmt: skip
    for (filt, res), bad in rr.diverged.items():
        n = len(rr.result.records[(filt, res)])
        if bad:
            print(f"replay {cfg.label}: {filt} + {res} DIVERGED in {len(bad)} of {n} runs "
                  f"(runs {', '.join(map(str, bad))}); no pose RMS is reported for them",
                  file=sys.stderr)  # fmt: skip
    for filt in cfg.filters:
        parts = []
        for res in cfg.resamplers:
            med = _q(rr.per_run[(filt, res)]["rms_pose_error"])[0]
            parts.append(f"{res} {med:.3f} m" if math.isfinite(med) else f"{res} diverged")
        dr = rr.dr_values.get("rms_pose_error", float("nan"))
        print(f"  {filt} median pose RMS: {', '.join(parts)}; dead reckoning {dr:.3f} m")
