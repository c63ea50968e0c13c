"""Run a study: simulate each seed's Trace once, replay every (filter, resampler) on it.

The unit of work is one run index (a *seed task*, :func:`run_seed`): it simulates the Trace of
that run once and replays each pending (filter, resampler) on the identical Trace with the same
filter seed, returning one record per run. :func:`run_study` dispatches the seed tasks to an
executor (:mod:`grr_env.study.executors`), writes each record atomically as it arrives
(:mod:`grr_env.study.store`) and skips the runs already on disk.

A record (:func:`replay`) holds per-step arrays (``T`` replayed steps, ``N`` particles, ``F``
landmarks; the step-``t`` entries compare the belief after step ``t`` with the true pose after
it, ``trace.true_poses[t + 1]``):

==================== ============ =====================================================
key                  shape        meaning
==================== ============ =====================================================
``times``            (T,)         elapsed time after each step [s]
``pose_mean``        (T, 3)       weighted mean pose (the estimate)
``pose_cov``         (T, 3, 3)    its covariance
``pose_error``       (T,)         xy distance of the estimate to the truth [m]
``heading_error``    (T,)         wrapped heading error [rad]
``nees``             (T,)         pose NEES (3 DOF; NaN: singular covariance)
``feature_rms``      (T,)         RMS error of the landmarks seen so far [m] (NaN: none)
``n_seen``           (T,)         landmarks seen so far
``ess``              (T,)         effective sample size before resampling
``resampled``        (T,)         the step resampled
``distinct``         (T,)         distinct ancestors of the step's resampling
``ancestors``        (T, N)       ancestor indices (``arange(N)`` when not resampled)
``eep``              (T,)         estimation error potential, eq. 3 (NaN: no resampling)
``dist_all``         (T,)         mean distance of the particles the resampler saw [m]
``grr_selected``     (T,)         GRR's selected-particle count (NaN: not GRR / none ran)
``grr_dist_selected`` (T,)        mean distance of GRR's selected particles [m] (NaN: none)
``rejection_ratio``, ``weight_cv``, ``groups_all_above_mean``, ``groups_even``,
``groups_qualifying``, ``weight_position_corr``
                     (T,)         GRR's mechanism, every resampler (grr_env.study.diagnostics)
``weights_reset``    (T,)         all weights underflowed this step
``final_feature_errors`` (F,)     per-landmark error at the end [m] (NaN: unseen)
``diverged_at``      ()           step where the filter diverged (-1: never)
``step_time``        (T,)         wall time of ``flt.step`` [s] (not deterministic)
``run_time``         ()           sum of ``step_time`` [s] (not deterministic)
``frame_*``                       one step's particle cloud for the Fig. 5 frame
==================== ============ =====================================================

:func:`run_study` stamps every record with its key and lengths (``schema_version``,
``key_*``, ``n_steps``, ``n_particles``, ``n_landmarks``; :mod:`grr_env.study.records`) and
checks each one it reads: a damaged record is rejected and recomputed. Every array with an axis
is per-step (first axis ``T``) unless its name starts with ``final_`` or ``frame_``, so arrays
added here later are checked too. Each worker runs :func:`warm_up` before its first run, so no
compile time lands in ``step_time``.

With unknown data association (``config.association == "ml"``) the landmark estimate is the best
particle's map, labelled by :class:`filters.association.AssociationScorer` (see
:mod:`grr_env.metrics`): ``feature_rms``, ``n_seen`` (true landmarks represented) and
``final_feature_errors`` use those labels, and the record adds:

============================== ====== ==================================================
key                            shape  meaning
============================== ====== ==================================================
``assoc_accuracy``             (T,)   fraction of (particle, true-landmark observation)
                                      pairs associated correctly this step (NaN: none)
``map_size``                   (T,)   landmarks in the best particle's map
``map_spurious``               (T,)   of them, not standing for a distinct true landmark
``map_missed``                 (T,)   true landmarks observed so far but not in the map
``assoc_accuracy_total``       ()     the run's association accuracy (all pairs)
``assoc_weighted_accuracy``    ()     the same, particles weighted (pre-resampling)
``clutter_association_rate``   ()     false detections fused with a true landmark's
                                      estimate, per (particle, false detection)
============================== ====== ==================================================
"""

from __future__ import annotations

import itertools
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from filters.motion import wrap_angle
from grr_env import metrics
from grr_env.study import diagnostics
from grr_env.study.config import StudyConfig, run_seeds
from grr_env.study.records import RecordKey, stamp
from grr_env.study.store import Record, RunStore

#: Record keys that hold wall-clock measurements (excluded from determinism checks).
TIMING_KEYS: tuple[str, ...] = ("step_time", "run_time")


@dataclass(frozen=True)
class SeedTask:
    """One run index and the (filter, resampler, run key) triples still to do on its Trace."""

    config: StudyConfig
    run_index: int
    combos: tuple[tuple[str, str, str], ...]


def simulate_trace(config: StudyConfig, run_index: int) -> Any:
    """The Trace of run ``run_index`` (a :class:`grr_env.trace.Trace`)."""
    from grr_env.simulate import simulate

    sim_seed, _ = run_seeds(config.seed, run_index)
    return simulate(
        config.load_world(), route=config.route, seed=sim_seed, config=config.sim_config()
    )


def replay(
    trace: Any,
    config: StudyConfig,
    filter_name: str,
    resampler: str,
    filter_seed: int,
    keep_frame: bool = False,
) -> Record:
    """Replay ``trace`` through one filter and collect the per-step record (module docstring)."""
    import filters

    if trace.true_poses is None:
        raise ValueError("the study needs a trace with ground truth (true_poses)")
    t_steps = len(trace) if config.max_steps is None else min(len(trace), config.max_steps)
    n = config.particles
    f = trace.n_landmarks
    true_lm = (
        np.asarray(trace.landmarks, dtype=np.float64)
        if trace.landmarks is not None
        else np.full((f, 2), np.nan)
    )
    params = config.params_for(resampler)
    ml = config.association == "ml"
    assoc_kw: dict[str, Any] = {}
    if ml:
        from filters.association import AssociationScorer

        assoc_kw = {
            "association": "ml",
            "association_params": config.filter_association_params() or None,
        }
        scorer = AssociationScorer(trace.truth_ids())
    flt = filters.make(
        filter_name,
        resampler=resampler,
        n_particles=n,
        seed=filter_seed,
        resample_threshold=config.resample_threshold,
        resampler_params=params or None,
        **assoc_kw,
        **trace.filter_params(),
    )
    flt.reset(np.asarray(trace.initial_pose, dtype=np.float64))
    truth = np.asarray(trace.true_poses, dtype=np.float64)[1 : t_steps + 1]

    nan = np.full(t_steps, np.nan)
    pose_mean = np.full((t_steps, 3), np.nan)
    pose_cov = np.full((t_steps, 3, 3), np.nan)
    feature_rms = nan.copy()
    n_seen = np.zeros(t_steps, dtype=np.int32)
    ess = nan.copy()
    resampled = np.zeros(t_steps, dtype=bool)
    distinct = np.zeros(t_steps, dtype=np.int32)
    anc_dtype = np.int16 if n < np.iinfo(np.int16).max else np.int32
    ancestors = np.zeros((t_steps, n), dtype=anc_dtype)
    eep = nan.copy()
    dist_all = nan.copy()
    grr_selected = nan.copy()
    grr_dist_sel = nan.copy()
    weights_reset = np.zeros(t_steps, dtype=bool)
    step_time = nan.copy()
    final_fe = np.full(f, np.nan)
    diverged_at = -1
    diag = diagnostics.StepDiagnostics(t_steps, diagnostics.grouping_for(config))
    frame: dict[str, Any] = {}
    frame_rank = -1
    frame_from = t_steps // 2
    if ml:
        assoc_acc = nan.copy()
        map_size = np.zeros(t_steps, dtype=np.int32)
        map_spurious = np.zeros(t_steps, dtype=np.int32)
        map_missed = np.zeros(t_steps, dtype=np.int32)

    for t in range(t_steps):
        control = trace.controls[t]
        obs = trace.observations(t)
        dt = float(trace.dt[t])
        if ml:
            ml_flt: Any = flt  # a filters.association.FastSLAM*ML
            keys_before = np.array(ml_flt.landmark_keys)
        t0 = time.perf_counter()
        try:
            flt.step(control, obs, dt)
        except filters.FilterDivergedError:
            diverged_at = t
            break
        step_time[t] = time.perf_counter() - t0
        b = flt.belief()
        diag.record(t, b, truth[t])
        pose_mean[t] = b.pose_mean
        pose_cov[t] = b.pose_cov
        lm_means, lm_seen = b.landmark_means, b.seen
        if ml:
            ab: Any = b  # an AssociationBelief
            pairs, correct = scorer.pairs, scorer.correct
            scorer.update(keys_before, ab)
            if scorer.pairs > pairs:
                assoc_acc[t] = (scorer.correct - correct) / (scorer.pairs - pairs)
            err = scorer.map_errors(ab.landmark_keys)
            map_size[t], map_spurious[t], map_missed[t] = err.map_size, err.spurious, err.missed
            lm_means, lm_seen = metrics.labelled_landmark_means(
                ab.landmark_means, scorer.labels[ab.landmark_keys], f
            )
        feature_rms[t] = metrics.feature_rms(lm_means, true_lm, lm_seen)
        n_seen[t] = int(np.count_nonzero(lm_seen))
        ess[t] = b.ess
        resampled[t] = b.resampled
        distinct[t] = b.distinct
        ancestors[t] = b.ancestors
        weights_reset[t] = b.weights_reset
        d_all = metrics.position_errors(b.pre_resample_poses, truth[t])
        dist_all[t] = float(np.mean(d_all))
        if b.resampled:
            eep[t] = metrics.eep(
                b.pre_resample_weights, b.pre_resample_poses, truth[t], b.ancestors
            )
        if b.grr is not None:
            grr_selected[t] = b.grr.n_selected
            if b.grr.n_selected:
                grr_dist_sel[t] = float(np.mean(d_all[b.grr.selected]))
        if keep_frame and t >= frame_from:
            # from mid-run on: the first step, replaced by the first with unequal weights
            # (an observation step), replaced by the first where GRR selected particles
            rank = _frame_rank(b)
            if not frame or rank > frame_rank:
                frame, frame_rank = _frame(b, truth[t], t), rank
        if t == t_steps - 1:
            final_fe = metrics.feature_errors(lm_means, true_lm, lm_seen)

    if diverged_at >= 0:
        ancestors[diverged_at:] = np.arange(n, dtype=anc_dtype)
    pose_error = metrics.position_errors(pose_mean, truth)
    heading = wrap_angle(pose_mean[:, 2] - truth[:, 2])
    rec: Record = {
        "times": np.asarray(trace.times, dtype=np.float64)[1 : t_steps + 1],
        "pose_mean": pose_mean,
        "pose_cov": pose_cov,
        "pose_error": pose_error,
        "heading_error": np.asarray(heading, dtype=np.float64),
        "nees": metrics.pose_nees(pose_mean, pose_cov, truth),
        "feature_rms": feature_rms,
        "n_seen": n_seen,
        "ess": ess,
        "resampled": resampled,
        "distinct": distinct,
        "ancestors": ancestors,
        "eep": eep,
        "dist_all": dist_all,
        "grr_selected": grr_selected,
        "grr_dist_selected": grr_dist_sel,
        "weights_reset": weights_reset,
        "final_feature_errors": final_fe,
        "diverged_at": np.asarray(diverged_at),
        "n_particles": np.asarray(n),
        "step_time": step_time,
        "run_time": np.asarray(float(np.nansum(step_time))),
    }
    rec.update(diag.arrays())
    rec.update(frame)
    if ml:
        rec.update(
            assoc_accuracy=assoc_acc,
            map_size=map_size,
            map_spurious=map_spurious,
            map_missed=map_missed,
            assoc_accuracy_total=np.asarray(scorer.accuracy),
            assoc_weighted_accuracy=np.asarray(scorer.weighted_accuracy),
            clutter_association_rate=np.asarray(scorer.clutter_association_rate),
        )
    return rec


def _frame_rank(b: Any) -> int:
    """2: GRR selected particles; 1: the weights differ (an observation step); 0: neither."""
    if b.grr is not None and b.grr.n_selected:
        return 2
    w = b.pre_resample_weights
    return 1 if float(np.max(w) - np.min(w)) > 0 else 0


def _frame(b: Any, true_pose: Any, t: int) -> dict[str, Any]:
    """The Fig. 5 frame: the particles GRR saw at step ``t`` and what it selected."""
    n = b.n_particles
    sel = b.grr.selected if b.grr is not None else np.zeros(n, dtype=bool)
    cells = b.grr.cells if b.grr is not None else np.zeros(n, dtype=np.intp)
    depth = b.grr.depth if b.grr is not None else -1
    return {
        "frame_step": np.asarray(t),
        "frame_poses": np.asarray(b.pre_resample_poses, dtype=np.float64),
        "frame_weights": np.asarray(b.pre_resample_weights, dtype=np.float64),
        "frame_selected": np.asarray(sel, dtype=bool),
        "frame_cells": np.asarray(cells, dtype=np.intp),
        "frame_depth": np.asarray(depth),
        "frame_true_pose": np.asarray(true_pose, dtype=np.float64),
    }


def run_seed(task: SeedTask) -> list[tuple[str, Record]]:
    """Simulate run ``task.run_index`` once and replay each pending (filter, resampler) on it."""
    trace = simulate_trace(task.config, task.run_index)
    _, filter_seed = run_seeds(task.config.seed, task.run_index)
    keep = task.run_index == task.config.frame_run
    out: list[tuple[str, Record]] = []
    for filter_name, resampler, key in task.combos:
        rec = replay(trace, task.config, filter_name, resampler, filter_seed, keep_frame=keep)
        rec["run_index"] = np.asarray(task.run_index)
        out.append((key, rec))
    return out


#: Steps of the warm-up replay (enough for observations, resampling and GRR's grouping).
WARM_STEPS: int = 30


def warm_up(config: StudyConfig) -> None:
    """Compile (or load from numba's cache) every kernel the study's runs call, before any
    timed step: replay :data:`WARM_STEPS` steps of each (filter, resampler) of ``config`` on a
    short simulated trace. :func:`run_study` calls it in every worker before its first run (and
    in this process when it runs the study itself); its results are discarded.

    The trace is ``config``'s own run 0 (a configuration whose world cannot be simulated, such
    as a replay of recorded data, warms on the built-in ``paper`` world: the kernels depend on
    the array types, not on the world)."""
    kw: dict[str, Any] = {
        "filters": config.filters,
        "resamplers": config.resamplers,
        "particles": config.particles,
        "resampler_params": config.resampler_params,
        "resample_threshold": config.resample_threshold,
        "association": config.association,
        "association_params": config.association_params,
        "runs": 1,
        "max_steps": WARM_STEPS,
    }
    try:
        cfg = StudyConfig(world=config.world, route=config.route, sim=config.sim, **kw)
        trace = simulate_trace(cfg, 0)
    except (ValueError, KeyError, TypeError, FileNotFoundError):
        cfg = StudyConfig(**kw)
        trace = simulate_trace(cfg, 0)
    for filter_name, resampler in cfg.combos():
        replay(trace, cfg, filter_name, resampler, filter_seed=0, keep_frame=True)


def iter_pending_tasks(
    config: StudyConfig,
    store: RunStore,
    on_done: Callable[[int], None] | None = None,
) -> Iterator[SeedTask]:
    """Seed tasks for the runs of ``config`` without a sound record in ``store``, generated
    lazily in run order (memory does not grow with ``config.runs``). Each record on disk is
    checked (:meth:`RunStore.load_checked`: a damaged one is rejected and its run is pending
    again); ``on_done(1)`` is called for every sound one."""
    h = store.config_hash
    for i, group in itertools.groupby(config.iter_run_keys(), key=lambda k: k[0]):
        combos: list[tuple[str, str, str]] = []
        for _, f, r, key in group:
            if store.load_checked(key, config.record_key(f, r, i, h)) is None:
                combos.append((f, r, key))
            elif on_done is not None:
                on_done(1)
        if combos:
            yield SeedTask(config, i, tuple(combos))


def pending_tasks(config: StudyConfig, store: RunStore) -> list[SeedTask]:
    """:func:`iter_pending_tasks` as a list (for small studies)."""
    return list(iter_pending_tasks(config, store))


@dataclass
class StudyResult:
    """Records of a finished study, keyed ``(filter, resampler)`` -> list over run index."""

    config: StudyConfig
    out_dir: Path
    records: dict[tuple[str, str], list[Record]]
    n_run_now: int

    def runs(self, filter_name: str, resampler: str) -> list[Record]:
        """The records of one (filter, resampler), in run order."""
        return self.records[(filter_name, resampler)]


class _Progress:
    """Finished filter runs: a tqdm bar (``mode="bar"``), a stderr line per finished tenth of
    the study (``"lines"``, for logs and pipes), or nothing (``"off"``)."""

    def __init__(self, total: int, mode: str, label: str) -> None:
        self.total, self.mode, self.label = total, mode, label
        self.done = 0
        self._tenth = 0
        self._bar: Any = None
        if mode == "bar":
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, unit="run", desc=label, leave=False)

    def __call__(self, n: int = 1) -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
        elif self.mode == "lines":
            tenth = self.done * 10 // max(self.total, 1)
            if tenth > self._tenth:
                self._tenth = tenth
                pct = self.done * 100 // max(self.total, 1)
                print(
                    f"{self.label}: {self.done}/{self.total} filter runs done ({pct}%)",
                    file=sys.stderr,
                    flush=True,
                )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _progress_mode(progress: bool | None) -> str:
    if progress is None:
        return "bar" if sys.stderr.isatty() else "lines"
    return "bar" if progress else "off"


def run_study(
    config: StudyConfig,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
    task_fn: Callable[[SeedTask], list[tuple[str, Record]]] | None = None,
    warm: Callable[[StudyConfig], None] | None = warm_up,
    label: str = "compare",
) -> StudyResult:
    """Run (or resume) ``config`` into ``out_dir``; returns every run's record.

    Tasks are generated lazily and executed with a bounded number in flight; each record is
    stamped with its key and lengths (:func:`grr_env.study.records.stamp`) and written
    atomically as it arrives; records on disk are checked, and damaged ones are rejected and
    recomputed (:meth:`RunStore.load_checked`).

    Args:
        config: the study.
        out_dir: output folder; records go to ``out_dir/runs/<config-hash>/``.
        workers: local worker processes (``None``: the core count; 1 runs in this process).
        scheduler: a dask.distributed scheduler address; overrides ``workers``.
        progress: ``True`` a tqdm bar, ``False`` nothing, ``None`` (default) a bar on a
            terminal and otherwise one stderr line per finished tenth of the study.
        task_fn: the seed-task function (default :func:`run_seed`; tests wrap it).
        warm: called with ``config`` in every worker before its first run (default
            :func:`warm_up`: no compile time inside a timed run); ``None``: no warm-up.
        label: the progress lines' prefix.
    """
    from grr_env.study.executors import execute

    config.validate_names()
    store = RunStore(out_dir, config)
    mode = _progress_mode(progress)
    bar = _Progress(config.n_filter_runs, mode, label)
    if mode == "lines":
        print(
            f"{label}: {config.n_filter_runs} filter runs ({config.runs} x "
            f"{len(config.combos())} filter/resampler pairs) in {store.dir}; "
            "a line per finished tenth",
            file=sys.stderr,
            flush=True,
        )
    expected: dict[str, RecordKey] = {}
    h = store.config_hash

    def tasks() -> Iterator[SeedTask]:
        for task in iter_pending_tasks(config, store, on_done=bar):
            for f, r, key in task.combos:
                expected[key] = config.record_key(f, r, task.run_index, h)
            yield task

    n_now = 0
    try:
        for results in execute(
            task_fn or run_seed,
            tasks(),
            workers=workers,
            scheduler=scheduler,
            initializer=warm,
            initargs=(config,),
        ):
            for key, rec in results:
                store.save(key, stamp(rec, expected.pop(key)))
                n_now += 1
                bar(1)
    finally:
        bar.close()
    return load_study(config, out_dir, n_run_now=n_now)


def load_study(config: StudyConfig, out_dir: str | Path, n_run_now: int = 0) -> StudyResult:
    """Load a finished study's records, each checked (:meth:`RunStore.load_checked`);
    ``FileNotFoundError`` names the first run without a sound record."""
    store = RunStore(out_dir, config)
    h = store.config_hash
    records: dict[tuple[str, str], list[Record]] = {c: [] for c in config.combos()}
    for i, f, r, key in config.iter_run_keys():
        rec = store.load_checked(key, config.record_key(f, r, i, h))
        if rec is None:
            raise FileNotFoundError(f"run {key} of configuration {h} not finished")
        records[(f, r)].append(rec)
    return StudyResult(config, Path(out_dir), records, n_run_now)


def iter_records(result: StudyResult) -> Iterator[tuple[str, str, int, Record]]:
    """``(filter, resampler, run index, record)`` over a study."""
    for (f, r), recs in result.records.items():
        for i, rec in enumerate(recs):
            yield f, r, i, rec
