"""Study configuration, its stable hash, and the per-run seeds.

A study is filters × resamplers × runs on one world and route. Run ``i`` simulates one Trace
from seed material derived from ``(seed, i)`` and every (filter, resampler) replays that same
Trace (common random numbers), each filter with the same filter seed — so a comparison is paired.

Keys. :meth:`StudyConfig.config_hash` covers everything that shapes the Trace and the filters
run on it *except* the choice of filters and resamplers and the run count: the world's content
(not only its name), the route, the study seed, the simulation settings (the fully resolved
:class:`grr_env.simulate.SimConfig`), ``max_steps``, the particle count, the resampling threshold
and :data:`RECORD_VERSION`. A run's key (:meth:`StudyConfig.run_key`) adds the filter, the
resampler, a hash of that resampler's parameters and the run index. Records live in
``DIR/runs/<config-hash>/<run-key>.npz``; adding a resampler or more runs reuses the finished
runs, and a study only ever reads the run keys it asks for, so a different configuration never
mixes with old results.

Unknown data association (``association="ml"``) and the sensor settings that go with it
(:class:`~grr_env.simulate.SimConfig` ``report_ids``, ``p_detect``, ``clutter_rate``) enter the
hash only when they differ from the defaults, so known-association configurations keep the hash
(and the stored runs) they had before these options existed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from grr_env.study.records import RecordKey

#: Bumped whenever the content of a run record changes meaning.
RECORD_VERSION: int = 1

#: SimConfig fields hashed only when they differ from these defaults (see the module docstring).
_SIM_HASHED_IF_SET: dict[str, Any] = {"report_ids": True, "p_detect": 1.0, "clutter_rate": 0.0}

#: Data association modes of a study (:data:`filters.association.ASSOCIATIONS`).
ASSOCIATIONS: tuple[str, ...] = ("known", "ml")

#: Table III's setting: paper world, one lap, FastSLAM 2.0, 50 particles, RSR vs GRR, 50 runs.
PAPER_RUNS: int = 50
PAPER_PARTICLES: int = 50


def _jsonable(obj: Any) -> Any:
    """Canonical JSON-able form (numpy scalars/arrays, tuples, mappings) for hashing."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float):
        return float(repr(obj)) if np.isfinite(obj) else repr(obj)
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _jsonable(dataclasses.asdict(obj))
    raise TypeError(f"cannot hash a configuration value of type {type(obj).__name__}: {obj!r}")


def stable_hash(obj: Any, length: int = 12) -> str:
    """Hex SHA-256 of the canonical JSON of ``obj`` (first ``length`` characters)."""
    text = json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


@dataclass(frozen=True)
class StudyConfig:
    """One comparison study.

    Attributes:
        world: built-in world name or a world JSON path (:func:`grr_env.world.load_world`).
        route: route name in the world.
        filters: filter names (:func:`filters.available_filters`).
        resamplers: resampler names (:func:`filters.available_resamplers`); the first of
            ``"rsr"`` (if present, else the first listed) is the paired baseline.
        particles: particle count ``N``.
        runs: number of runs (seeds) ``R``.
        seed: study seed; run ``i``'s seeds derive from ``(seed, i)`` (:func:`run_seeds`).
        resampler_params: per resampler name, keyword parameters (e.g.
            ``{"grr": {"group_fraction": 0.2, "evenness": 0.3}}``); absent: the defaults.
        sim: overrides of :class:`grr_env.simulate.SimConfig` fields (noise regime, ...).
        max_steps: replay at most this many steps of each trace (``None``: the whole route).
        resample_threshold: ``None`` resamples every step (the paper); else ``ESS < f N``.
        frame_run: the run whose particle frame (Fig. 5) is kept in its records.
        association: ``"known"`` (the paper) or ``"ml"``: the sensor reports no identities
            (``sim["report_ids"] = False`` is implied) and the filters associate per particle
            by maximum likelihood (:mod:`filters.association`).
        association_params: :class:`filters.association.AssociationParams` fields for
            ``"ml"``; with ``prune`` true, ``max_range``/``min_range``/``fov`` default to the
            sensor's.
    """

    world: str = "paper"
    route: str = "lap"
    filters: tuple[str, ...] = ("fastslam2",)
    resamplers: tuple[str, ...] = ("rsr", "grr")
    particles: int = PAPER_PARTICLES
    runs: int = PAPER_RUNS
    seed: int = 0
    resampler_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    sim: Mapping[str, Any] = field(default_factory=dict)
    max_steps: int | None = None
    resample_threshold: float | None = None
    frame_run: int = 0
    association: str = "known"
    association_params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "filters", tuple(self.filters))
        object.__setattr__(self, "resamplers", tuple(self.resamplers))
        object.__setattr__(
            self, "resampler_params", {k: dict(v) for k, v in dict(self.resampler_params).items()}
        )
        object.__setattr__(self, "sim", dict(self.sim))
        object.__setattr__(self, "association_params", dict(self.association_params))
        self.validate_values()

    # ------------------------------------------------------------------ validation
    def validate_values(self) -> None:
        """Check the plain values (names are checked by :meth:`validate_names`)."""
        if not self.filters:
            raise ValueError("filters: at least one filter is needed")
        if not self.resamplers:
            raise ValueError("resamplers: at least one resampler is needed")
        for name, seq in (("filters", self.filters), ("resamplers", self.resamplers)):
            if len(set(seq)) != len(seq):
                raise ValueError(f"{name}: duplicate names in {', '.join(seq)}")
        if isinstance(self.particles, bool) or not isinstance(self.particles, int | np.integer):
            raise TypeError(f"particles must be an int, got {self.particles!r}")
        if self.particles < 2:
            raise ValueError(f"particles must be >= 2, got {self.particles}")
        if isinstance(self.runs, bool) or not isinstance(self.runs, int | np.integer):
            raise TypeError(f"runs must be an int, got {self.runs!r}")
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1, got {self.runs}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise TypeError(f"seed must be an int, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or None, got {self.max_steps}")
        if self.resample_threshold is not None and not 0.0 < self.resample_threshold <= 1.0:
            raise ValueError(
                f"resample_threshold must be None or in (0, 1], got {self.resample_threshold}"
            )
        if not 0 <= self.frame_run:
            raise ValueError(f"frame_run must be >= 0, got {self.frame_run}")
        if self.association not in ASSOCIATIONS:
            raise ValueError(
                f"association: unknown {self.association!r}; valid: {', '.join(ASSOCIATIONS)}"
            )
        if self.association_params and self.association != "ml":
            raise ValueError("association_params only apply with association='ml'")
        unknown = set(self.resampler_params) - set(self.resamplers)
        if unknown:
            raise ValueError(
                "resampler_params given for resamplers not in the study: "
                + ", ".join(sorted(unknown))
            )

    def validate_names(self) -> None:
        """Check world, route, filter and resampler names (errors list the valid ones)."""

        world = self.load_world()
        world.route(self.route)
        self.validate_filters()

    def validate_filters(self) -> None:
        """Check the filter and resampler names and the resamplers' parameters (errors list
        the valid names)."""
        import filters

        valid_f = list(filters.available_filters())
        for f in self.filters:
            if f not in valid_f:
                raise ValueError(f"unknown filter {f!r}; valid: {', '.join(valid_f)}")
        valid_r = list(filters.available_resamplers())
        for r in self.resamplers:
            if r not in valid_r:
                raise ValueError(f"unknown resampler {r!r}; valid: {', '.join(valid_r)}")
        for r in self.resamplers:  # parameters: the resampler's own validation
            filters.get_resampler(r, **self.params_for(r))
        sim = self.sim_config()
        if self.association == "ml":
            from filters.association import AssociationParams

            AssociationParams.from_mapping(self.filter_association_params(sim))

    # ------------------------------------------------------------------ derived
    @property
    def baseline(self) -> str:
        """The paired baseline resampler: ``"rsr"`` if in the study, else the first one."""
        return "rsr" if "rsr" in self.resamplers else self.resamplers[0]

    def params_for(self, resampler: str) -> dict[str, Any]:
        """Parameters of ``resampler`` in this study (empty: its defaults)."""
        return dict(self.resampler_params.get(resampler, {}))

    def load_world(self) -> Any:
        """The :class:`grr_env.world.World` of this study."""
        from grr_env.world import load_world

        return load_world(self.world)

    def sim_config(self) -> Any:
        """The :class:`grr_env.simulate.SimConfig` with :attr:`sim` applied."""
        from grr_env.simulate import SimConfig

        base = SimConfig()
        names = {f.name for f in dataclasses.fields(base)}
        unknown = set(self.sim) - names
        if unknown:
            raise ValueError(
                f"unknown simulation setting(s) {', '.join(sorted(unknown))}; "
                f"valid: {', '.join(sorted(names))}"
            )
        sim = dict(self.sim)
        if self.association == "ml":
            if sim.get("report_ids", False):
                raise ValueError("sim: report_ids=True contradicts association='ml'")
            sim["report_ids"] = False
        return dataclasses.replace(base, **sim)

    def filter_association_params(self, sim: Any | None = None) -> dict[str, Any]:
        """``association_params`` for :func:`filters.make` (``"ml"`` studies): with ``prune``,
        the sensor's ``max_range``, ``min_range`` and ``fov`` fill in what is not given."""
        params = dict(self.association_params)
        if params.get("prune"):
            cfg = sim if sim is not None else self.sim_config()
            for name in ("max_range", "min_range", "fov"):
                params.setdefault(name, float(getattr(cfg, name)))
        return params

    def combos(self) -> list[tuple[str, str]]:
        """All (filter, resampler) pairs, filters outermost."""
        return [(f, r) for f in self.filters for r in self.resamplers]

    # ------------------------------------------------------------------ keys
    def key_dict(self) -> dict[str, Any]:
        """What :meth:`config_hash` covers (see the module docstring)."""
        sim = dataclasses.asdict(self.sim_config())
        for name, default in _SIM_HASHED_IF_SET.items():
            if name in sim and sim[name] == default:
                del sim[name]
        key: dict[str, Any] = {
            "record_version": RECORD_VERSION,
            "world": self.load_world().to_dict(),
            "route": self.route,
            "seed": int(self.seed),
            "sim": sim,
            "max_steps": self.max_steps,
            "particles": int(self.particles),
            "resample_threshold": self.resample_threshold,
            "frame_run": int(self.frame_run),
        }
        if self.association != "known":
            key["association"] = self.association
            key["association_params"] = dict(self.association_params)
        return key

    def config_hash(self) -> str:
        """Stable 12-hex-digit hash of :meth:`key_dict`."""
        return stable_hash(self.key_dict())

    def params_tag(self, resampler: str) -> str:
        """``default`` or the 8-digit hash of ``resampler``'s parameters (in the run key)."""
        params = self.params_for(resampler)
        return stable_hash(params, 8) if params else "default"

    def run_key(self, filter_name: str, resampler: str, run_index: int) -> str:
        """File stem of one run: ``<filter>__<resampler>-<params hash>__r<index>``."""
        return f"{filter_name}__{resampler}-{self.params_tag(resampler)}__r{int(run_index):04d}"

    def record_key(
        self, filter_name: str, resampler: str, run_index: int, config_hash: str | None = None
    ) -> RecordKey:
        """What the record of one run must say about itself (:mod:`grr_env.study.records`);
        ``config_hash``: :meth:`config_hash` if already known (it reads the world)."""
        return RecordKey(
            config_hash=config_hash or self.config_hash(),
            filter=filter_name,
            resampler=resampler,
            params=self.params_tag(resampler),
            run_index=int(run_index),
        )

    @property
    def n_filter_runs(self) -> int:
        """Filter runs of the study: runs x filters x resamplers."""
        return int(self.runs) * len(self.filters) * len(self.resamplers)

    def iter_run_keys(self) -> Iterator[tuple[int, str, str, str]]:
        """``(run index, filter, resampler, run key)`` of every run, generated lazily (run
        index outermost), so any run count costs constant memory."""
        combos = self.combos()
        for i in range(self.runs):
            for f, r in combos:
                yield i, f, r, self.run_key(f, r, i)

    def all_run_keys(self) -> list[tuple[int, str, str, str]]:
        """:meth:`iter_run_keys` as a list (for small studies)."""
        return list(self.iter_run_keys())

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (written beside the records)."""
        d = dataclasses.asdict(self)
        d["filters"] = list(self.filters)
        d["resamplers"] = list(self.resamplers)
        return dict(_jsonable(d))


def run_seeds(study_seed: int, run_index: int) -> tuple[int, int]:
    """``(simulation seed, filter seed)`` of run ``run_index``, from ``SeedSequence``.

    Derived from ``numpy.random.SeedSequence(study_seed, spawn_key=(run_index,))``, so a run's
    seeds depend only on the study seed and its index — not on the run count, the executor or
    the order runs finish in.
    """
    ss = np.random.SeedSequence(int(study_seed), spawn_key=(int(run_index),))
    sim_ss, flt_ss = ss.spawn(2)
    return (
        int(sim_ss.generate_state(1, np.uint64)[0] >> np.uint64(1)),
        int(flt_ss.generate_state(1, np.uint64)[0] >> np.uint64(1)),
    )
