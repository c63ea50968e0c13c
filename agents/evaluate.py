"""Evaluate a policy on ``GRRSlam-v0``: returns, exploration, estimation error, collisions.

A *policy* is a trained model (a run directory or a ``.zip``; see :func:`agents.train.load_model`)
or a baseline name (:data:`BASELINES`): ``autopilot`` (:class:`agents.policies.WaypointAutopilot`),
``random`` (:class:`agents.policies.RandomPolicy`) or ``greedy``
(:class:`agents.greedy.GreedyExplorer`). Episode ``i`` is ``env.reset(seed=seed + i)``; scripted
policies are rebuilt for each episode (the random policy seeded with the episode's seed, so one
seed gives one action sequence).

Per episode (:class:`EpisodeResult`), with the comparison harness's metric definitions
(:mod:`grr_env.metrics`) where they apply:

========================  ====================================================================
``ret``                   undiscounted return (the env's reward, all terms)
``landmarks``             landmarks in the map at the end (the belief's ``seen`` count)
``pose_rms``              per-run RMS position error [m] over the episode's steps
                          (:func:`grr_env.metrics.run_rms` of ``info["pose_error"]``)
``final_pose_error``      position error at the last step [m]
``map_error``             RMS landmark error over the mapped landmarks at the end [m]
                          (:func:`grr_env.metrics.feature_rms`; NaN when none is mapped)
``map_rms``               per-run RMS of the per-step map error over the steps with a map [m]
``nees``                  mean over steps of the pose NEES (:func:`grr_env.metrics.pose_nees`,
                          3 DOF; read from the env's belief for analysis, never by the policy)
``collided``              the episode ended on a wall
``steps``                 steps taken
========================  ====================================================================

Summaries (:class:`EvalReport.summary`) give mean, sample std and a 95% Student-t half-width
over episodes (for ``pose_rms``/``map_rms`` the mean and std are Table III's reading,
:func:`grr_env.metrics.table_rms`) and the collision count.

**Pairing a policy with each filter.** :func:`evaluate_paired` runs the same policy with the same
episode seeds on envs that differ only in ``resampler`` (RSR and GRR by default) and reports the
per-metric paired differences (:func:`grr_env.study.stats.paired_mean_difference`: mean
difference, bootstrap 95% interval, Wilcoxon signed-rank p). The env gives both filters the same
world noise for the same actions (common random numbers). A policy that acts on the belief (the
autopilot, the greedy explorer, a learned policy) drives differently once the beliefs differ, so
the difference measures *policy + filter* as a closed loop; the random policy's actions depend
only on the seed, so with it both filters see identical trajectories and measurements.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from scipy import stats

import grr_env  # noqa: F401  (registers GRRSlam-v0)
from agents.greedy import GreedyExplorer
from agents.policies import RandomPolicy, WaypointAutopilot
from grr_env import metrics
from grr_env.registration import ENV_ID
from grr_env.study.stats import PairedResult, paired_mean_difference

#: Baseline policy names.
BASELINES: tuple[str, ...] = ("autopilot", "random", "greedy")

#: Per-episode metrics summarised and compared (fields of :class:`EpisodeResult`).
METRICS: tuple[str, ...] = (
    "ret",
    "landmarks",
    "pose_rms",
    "final_pose_error",
    "map_error",
    "map_rms",
    "nees",
    "collided",
    "steps",
)


class Policy(Protocol):
    """Anything with stable-baselines3's ``predict`` signature."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]: ...


#: ``factory(env, episode_seed) -> policy`` builds the policy for one episode.
PolicyFactory = Callable[[gym.Env[Any, Any], int], Policy]


@dataclass(frozen=True)
class PolicySpec:
    """A policy to evaluate: its name, a per-episode factory and the env it expects.

    Attributes:
        name: ``autopilot``, ``random``, ``greedy`` or the model's path.
        factory: builds the policy for an episode from the (reset) env and the episode seed.
        env_kwargs: ``gym.make`` arguments (a trained model's, from its ``config.json``, or
            empty for baselines: the env's defaults).
        deterministic: passed to ``predict``.
        wrapper: applied to each env the policy runs on (a trained model's observation
            wrapper, e.g. :class:`agents.observations.WallRanges`).
    """

    name: str
    factory: PolicyFactory
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    deterministic: bool = True
    wrapper: Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]] | None = None


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's metrics (see the module docstring)."""

    seed: int
    steps: int
    ret: float
    landmarks: int
    pose_rms: float
    final_pose_error: float
    map_error: float
    map_rms: float
    nees: float
    collided: bool
    truncated: bool
    #: ``(steps,)`` the position error [m] at every step (for :func:`equal_time_pose_rms`; not
    #: in :meth:`as_dict`).
    pose_errors: tuple[float, ...] = field(default=(), repr=False, compare=False)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (without ``pose_errors``)."""
        d = asdict(self)
        d.pop("pose_errors", None)
        return d


@dataclass(frozen=True)
class EvalReport:
    """Episodes of one policy on one env configuration, and their summary."""

    policy: str
    env_kwargs: dict[str, Any]
    episodes: tuple[EpisodeResult, ...]

    def values(self, metric: str) -> NDArray[np.float64]:
        """``(E,)`` the metric over episodes (booleans as 0/1)."""
        if metric not in METRICS:
            raise ValueError(f"metric: unknown {metric!r}; valid: {', '.join(METRICS)}")
        return np.array([float(getattr(e, metric)) for e in self.episodes], dtype=np.float64)

    @property
    def summary(self) -> dict[str, dict[str, float]]:
        """Per metric: ``mean``, ``std`` (ddof=1), ``ci95`` (t half-width), ``n`` (finite)."""
        out: dict[str, dict[str, float]] = {}
        for m in METRICS:
            v = self.values(m)
            v = v[np.isfinite(v)]
            n = int(v.size)
            if m in ("pose_rms", "map_rms"):
                mean, std = metrics.table_rms(v) if n else (math.nan, math.nan)
            else:
                mean = float(v.mean()) if n else math.nan
                std = float(v.std(ddof=1)) if n > 1 else math.nan
            half = float(stats.t.ppf(0.975, n - 1) * std / math.sqrt(n)) if n > 1 else math.nan
            out[m] = {"mean": mean, "std": std, "ci95": half, "n": float(n)}
        out["collisions"] = {
            "count": float(sum(e.collided for e in self.episodes)),
            "rate": float(np.mean([e.collided for e in self.episodes])) if self.episodes else 0.0,
        }
        return out

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict: policy, env, episodes and summary."""
        return {
            "policy": self.policy,
            "env_kwargs": dict(self.env_kwargs),
            "episodes": [e.as_dict() for e in self.episodes],
            "summary": self.summary,
        }


# ---------------------------------------------------------------------------------- policies


def _autopilot(env: gym.Env[Any, Any], seed: int) -> Policy:
    return WaypointAutopilot.from_env(env)


def _random(env: gym.Env[Any, Any], seed: int) -> Policy:
    return RandomPolicy(env, seed=seed)


def _greedy(env: gym.Env[Any, Any], seed: int) -> Policy:
    return GreedyExplorer.from_env(env)


_BASELINE_FACTORIES: dict[str, PolicyFactory] = {
    "autopilot": _autopilot,
    "random": _random,
    "greedy": _greedy,
}


def baseline(name: str) -> PolicySpec:
    """The :class:`PolicySpec` of a baseline; ``ValueError`` listing the valid names."""
    if name not in _BASELINE_FACTORIES:
        raise ValueError(f"unknown baseline {name!r}; valid: {', '.join(BASELINES)}")
    return PolicySpec(name=name, factory=_BASELINE_FACTORIES[name])


def baseline_env_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A model's env arguments for a scripted baseline on the same episodes: the same worlds,
    noise and rewards, with the ``belief`` observation the baselines read (a deep copy; the
    ``egocentric`` block is dropped)."""
    kw = copy.deepcopy(env_kwargs)
    cfg = kw.setdefault("config", {})
    cfg["observation"] = "belief"
    cfg.pop("egocentric", None)
    return kw


def comparison_env_kwargs(env_kwargs: dict[str, Any], world: str) -> dict[str, Any]:
    """A model's env arguments for comparing it with the baselines on ``world`` (a deep copy):
    ``world`` set, and on ``"random"`` the env's default random worlds, whatever the model
    trained on (a training ``config["random_world"]``, e.g. mirrored worlds, is dropped), so that
    every model meets the same worlds. Give the baselines :func:`baseline_env_kwargs` of the
    result, and run the model with :func:`with_env_kwargs` of it: passed to :func:`evaluate` as
    ``env_kwargs`` it would be merged over the model's own and the dropped key would return."""
    kw = copy.deepcopy(env_kwargs)
    kw["world"] = world
    kw.setdefault("config", {}).pop("random_world", None)
    return kw


def episode_env_kwargs(
    env_kwargs: dict[str, Any], drop_observation: bool = False
) -> dict[str, Any]:
    """The env arguments that decide an episode's world and noise (a deep copy): off random
    worlds without a ``config["random_world"]`` block (unused there), and with
    ``drop_observation`` without ``config["observation"]`` and ``config["egocentric"]`` (a
    policy and greedy read different observations of the same episode). Two runs are paired by
    seed iff these agree."""
    out = copy.deepcopy(dict(env_kwargs))
    cfg = out.setdefault("config", {})
    if out.get("world", "paper") != "random":
        cfg.pop("random_world", None)
    if drop_observation:
        cfg.pop("observation", None)
        cfg.pop("egocentric", None)
    return out


def unpaired_runs(runs: dict[str, dict[str, Any]]) -> list[str]:
    """Labels ``"{world}/{policy}"`` of the runs in ``runs`` (label -> a run's dict with its
    ``env_kwargs``, as the exploration harness records them) whose episodes are not greedy's
    on the same world: their :func:`episode_env_kwargs` but for the observation differ from
    ``"{world}/greedy"``'s. Worlds without a greedy run are not checked."""
    bad: list[str] = []
    for world in ("random", "paper"):
        greedy = runs.get(f"{world}/greedy")
        if greedy is None:
            continue
        ref = episode_env_kwargs(greedy["env_kwargs"], drop_observation=True)
        for other in ("policy", "random", "reflex", "base"):
            run = runs.get(f"{world}/{other}")
            if run is not None and episode_env_kwargs(run["env_kwargs"], True) != ref:
                bad.append(f"{world}/{other}")
    return bad


def with_env_kwargs(spec: PolicySpec, env_kwargs: dict[str, Any]) -> PolicySpec:
    """``spec`` run on exactly ``env_kwargs`` (a deep copy): its own env arguments *replaced*.

    :func:`evaluate`'s ``env_kwargs`` are merged over the spec's own (:func:`merge_env_kwargs`),
    so a key they leave out stays the spec's. Until round 15 the exploration harness
    (``examples/evaluate_exploration.py``) removed the training ``config["random_world"]`` from
    the override only; the model's own copy survived the merge, and every model ran on mirrored
    random worlds while its greedy pair ran on the default ones: different worlds and, since the
    mirror is a draw of the world's generator, different noise on every episode. A comparison
    of a model with a baseline must run the model through this."""
    return replace(spec, env_kwargs=copy.deepcopy(env_kwargs))


def model_policy(
    path: str | Path, algo: str | None = None, deterministic: bool = True
) -> PolicySpec:
    """The :class:`PolicySpec` of a trained model (``FileNotFoundError`` if it is missing).

    The env arguments come from the run's ``config.json``; the observation space is checked
    against each env it is evaluated on (``ValueError`` naming the differing keys).
    """
    from agents.train import check_spaces, load_model  # torch only when a model is used

    model, cfg = load_model(path, algo=algo)
    env_kwargs = cfg.resolved_env_kwargs() if cfg is not None else {}
    wrapper = cfg.wrapper() if cfg is not None else None

    def factory(env: gym.Env[Any, Any], seed: int) -> Policy:
        check_spaces(model, env)
        return model

    return PolicySpec(
        name=str(path),
        factory=factory,
        env_kwargs=env_kwargs,
        deterministic=deterministic,
        wrapper=wrapper,
    )


class ZeroResidual:
    """The zero action: on a residual run's wrapper (:class:`agents.residual.GreedyResidual`)
    the env receives exactly the base controller's action, so this is the base alone."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = tuple(shape)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], None]:
        """``(zeros(shape), None)`` for one observation."""
        return np.zeros(self.shape, dtype=np.float32), None


def base_policy(path: str | Path) -> PolicySpec:
    """The :class:`PolicySpec` of a residual run's base controller alone (name ``"base"``): the
    run's env arguments and wrapper (its ``config.json``: ``base_policy``, ``base_cruise``, the
    observation) with a zero residual, so a comparison with the run shows what the learned
    residual adds to its base. Needs only the run's ``config.json``; ``ValueError`` when the
    run has none or no ``base_policy``."""
    from agents.train import MODEL_FILE, read_run_config  # torch only when a run is used

    p = Path(path)
    cfg = read_run_config(p / MODEL_FILE if p.is_dir() else p)
    if cfg is None or cfg.base_policy is None:
        raise ValueError(f"{path}: not a residual run (no config.json with a base_policy)")

    def factory(env: gym.Env[Any, Any], seed: int) -> Policy:
        shape = env.action_space.shape
        assert shape is not None
        return ZeroResidual(shape)

    return PolicySpec(
        name="base", factory=factory, env_kwargs=cfg.resolved_env_kwargs(), wrapper=cfg.wrapper()
    )


def resolve_policy(name_or_path: str | Path, algo: str | None = None) -> PolicySpec:
    """A baseline name or a model path (see :func:`baseline`, :func:`model_policy`)."""
    if isinstance(name_or_path, str) and name_or_path in BASELINES:
        return baseline(name_or_path)
    p = Path(name_or_path)
    if not (p.exists() or p.with_name(p.name + ".zip").exists()):
        raise FileNotFoundError(
            f"{str(name_or_path)!r} is neither a baseline ({', '.join(BASELINES)}) nor an "
            "existing model file or run directory"
        )
    return model_policy(p, algo=algo)


# ---------------------------------------------------------------------------------- episodes


def run_episode(env: gym.Env[Any, Any], spec: PolicySpec, seed: int) -> EpisodeResult:
    """One episode of ``spec`` on ``env`` from ``env.reset(seed=seed)``."""
    obs, info = env.reset(seed=seed)
    policy = spec.factory(env, seed)
    unwrapped: Any = env.unwrapped
    pose_err: list[float] = []
    map_err: list[float] = []
    nees: list[float] = []
    ret = 0.0
    steps = 0
    terminated = truncated = False
    episode_start = True
    while not (terminated or truncated):
        action, _ = policy.predict(
            obs,
            state=None,
            episode_start=np.array([episode_start]),
            deterministic=spec.deterministic,
        )
        episode_start = False
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        steps += 1
        pose_err.append(float(info["pose_error"]))
        map_err.append(float(info["map_error"]) if info["n_seen"] > 0 else math.nan)
        b = unwrapped.belief
        nees.append(float(metrics.pose_nees(b.pose_mean, b.pose_cov, info["true_pose"])))
    final_map = float(info["map_error"]) if info["n_seen"] > 0 else math.nan
    nees_arr = np.asarray(nees)
    nees_ok = nees_arr[np.isfinite(nees_arr)]
    return EpisodeResult(
        seed=int(seed),
        steps=steps,
        ret=ret,
        landmarks=int(info["n_seen"]),
        pose_rms=metrics.run_rms(np.asarray(pose_err)),
        final_pose_error=float(info["pose_error"]),
        map_error=final_map,
        map_rms=metrics.run_rms(np.asarray(map_err)),
        nees=float(nees_ok.mean()) if nees_ok.size else math.nan,
        collided=bool(info.get("collided", False)),
        truncated=bool(truncated),
        pose_errors=tuple(pose_err),
    )


def merge_env_kwargs(
    base: dict[str, Any] | None, override: dict[str, Any] | None
) -> dict[str, Any]:
    """``override`` over ``base`` (``gym.make`` arguments); their ``config`` dicts are merged
    key by key, and the config's nested dicts (``reward``, ``sim``, ...) one level deeper.

    A ``None`` value in ``override``, at any of these levels, *removes* the key, so the env's
    default applies: ``{"config": {"random_world": None}}`` runs a model trained on mirrored
    worlds on the env's default random worlds (``grr-slam evaluate MODEL --env-config
    '{"random_world": null}'``). Every env default that is itself ``None`` (``max_steps``)
    means the same either way."""
    out = copy.deepcopy(dict(base or {}))
    for key, value in (override or {}).items():
        if value is None:
            out.pop(key, None)
        elif key == "config" and isinstance(out.get("config"), dict) and isinstance(value, dict):
            cfg = out["config"]
            for ck, cv in value.items():
                if cv is None:
                    cfg.pop(ck, None)
                elif isinstance(cfg.get(ck), dict) and isinstance(cv, dict):
                    merged = {**cfg[ck], **copy.deepcopy(cv)}
                    cfg[ck] = {k: v for k, v in merged.items() if v is not None}
                else:
                    cfg[ck] = copy.deepcopy(cv)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _episode_seeds(episodes: int, seed: int) -> list[int]:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes: expected an int >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
    return [seed + i for i in range(episodes)]


def evaluate(
    spec: PolicySpec | str | Path,
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[int, EpisodeResult], None] | None = None,
) -> EvalReport:
    """``episodes`` episodes of a policy; ``env_kwargs`` override the policy's own.

    Args:
        spec: a :class:`PolicySpec`, a baseline name or a model path.
        episodes: episode count (seeds ``seed, seed + 1, ...``).
        seed: first episode seed.
        env_kwargs: ``gym.make("GRRSlam-v0", ...)`` arguments merged over the policy's
            (:func:`merge_env_kwargs`: a ``None`` value removes a key; to run a policy on
            exactly some arguments, pass :func:`with_env_kwargs` of it).
        progress: called after each episode with its index and result.
    """
    if not isinstance(spec, PolicySpec):
        spec = resolve_policy(spec)
    seeds = _episode_seeds(episodes, seed)
    kwargs = merge_env_kwargs(spec.env_kwargs, env_kwargs)
    env = gym.make(ENV_ID, **kwargs)
    if spec.wrapper is not None:
        env = spec.wrapper(env)
    results: list[EpisodeResult] = []
    try:
        for i, s in enumerate(seeds):
            r = run_episode(env, spec, s)
            results.append(r)
            if progress is not None:
                progress(i, r)
    finally:
        env.close()
    return EvalReport(policy=spec.name, env_kwargs=kwargs, episodes=tuple(results))


@dataclass(frozen=True)
class PairedReport:
    """One policy with several resamplers on the same seeds, and the paired differences of
    each resampler against the first (``baseline``)."""

    policy: str
    reports: dict[str, EvalReport]
    baseline: str
    differences: dict[str, dict[str, PairedResult]]

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict."""
        return {
            "policy": self.policy,
            "baseline": self.baseline,
            "reports": {k: r.as_dict() for k, r in self.reports.items()},
            "differences": {
                k: {m: p.as_dict() for m, p in d.items()} for k, d in self.differences.items()
            },
        }


def paired_differences(
    treatment: EvalReport, baseline_report: EvalReport, seed: int = 0
) -> dict[str, PairedResult]:
    """Per metric, :func:`~grr_env.study.stats.paired_mean_difference` (treatment − baseline)
    over episodes with the same seeds (``ValueError`` if the seeds differ)."""
    a = [e.seed for e in treatment.episodes]
    b = [e.seed for e in baseline_report.episodes]
    if a != b:
        raise ValueError("paired comparison needs the same episode seeds in both reports")
    return {
        m: paired_mean_difference(treatment.values(m), baseline_report.values(m), seed=seed)
        for m in METRICS
    }


def evaluate_paired(
    spec: PolicySpec | str | Path,
    resamplers: Sequence[str] = ("rsr", "grr"),
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[str, int, EpisodeResult], None] | None = None,
) -> PairedReport:
    """The same policy and seeds with each resampler; differences against ``resamplers[0]``."""
    if not isinstance(spec, PolicySpec):
        spec = resolve_policy(spec)
    names = list(resamplers)
    if len(names) < 1 or len(set(names)) != len(names):
        raise ValueError(f"resamplers: expected distinct names, got {names}")
    if env_kwargs and "resampler" in env_kwargs:
        raise ValueError("env_kwargs: pass the resamplers as `resamplers`, not 'resampler'")
    reports: dict[str, EvalReport] = {}
    for name in names:
        cb = None if progress is None else (lambda i, r, name=name: progress(name, i, r))
        reports[name] = evaluate(
            spec, episodes, seed, {**(env_kwargs or {}), "resampler": name}, progress=cb
        )
    base = names[0]
    diffs = {n: paired_differences(reports[n], reports[base]) for n in names[1:]}
    return PairedReport(policy=spec.name, reports=reports, baseline=base, differences=diffs)


def equal_time_pose_rms(
    a: EvalReport, b: EvalReport
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Per episode, the RMS position error [m] of ``a`` and of ``b`` over the first ``K`` steps,
    ``K`` the shorter of the two episodes on that seed (both drove for the same time).

    A policy that survives longer drives longer and gathers more drift; this compares the two
    over equal driving time. Returns ``(rms_a, rms_b, K)``, each ``(E,)``; ``ValueError`` if
    the seeds differ.
    """
    if [e.seed for e in a.episodes] != [e.seed for e in b.episodes]:
        raise ValueError("equal-time comparison needs the same episode seeds in both reports")
    ra, rb, ks = [], [], []
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        k = min(len(ea.pose_errors), len(eb.pose_errors))
        if k == 0:
            raise ValueError(f"seed {ea.seed}: no per-step pose errors recorded")
        ra.append(metrics.run_rms(np.asarray(ea.pose_errors[:k])))
        rb.append(metrics.run_rms(np.asarray(eb.pose_errors[:k])))
        ks.append(k)
    return np.asarray(ra), np.asarray(rb), np.asarray(ks, dtype=np.int64)


# ---------------------------------------------------------------------------------- printing

_LABELS: dict[str, str] = {
    "ret": "return",
    "landmarks": "landmarks discovered",
    "pose_rms": "RMS pose error [m]",
    "final_pose_error": "final pose error [m]",
    "map_error": "final map error [m]",
    "map_rms": "RMS map error [m]",
    "nees": "mean pose NEES",
    "collided": "collision rate",
    "steps": "steps",
}


def format_report(report: EvalReport) -> str:
    """A text table of a report's summary."""
    s = report.summary
    n = len(report.episodes)
    lines = [f"{report.policy}: {n} episode(s), env {report.env_kwargs or 'defaults'}"]
    for m in METRICS:
        v = s[m]
        ci = "" if not math.isfinite(v["ci95"]) else f" ± {v['ci95']:.4g}"
        sd = "" if not math.isfinite(v["std"]) else f"  (std {v['std']:.4g})"
        lines.append(f"  {_LABELS[m]:<22} {v['mean']:.4g}{ci}{sd}")
    c = s["collisions"]
    lines.append(f"  {'collisions':<22} {int(c['count'])}/{n}")
    return "\n".join(lines)


def format_paired(report: PairedReport) -> str:
    """Text tables of a paired report: each resampler, then the differences."""
    parts = [format_report(r) for r in report.reports.values()]
    for name, diffs in report.differences.items():
        lines = [f"{name} − {report.baseline} (same policy, same seeds; paired):"]
        for m in METRICS:
            d = diffs[m]
            lines.append(
                f"  {_LABELS[m]:<22} {d.diff:+.4g}  [{d.diff_low:+.4g}, {d.diff_high:+.4g}]  "
                f"p = {d.p:.3g}  (n = {d.n})"
            )
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


__all__ = [
    "BASELINES",
    "METRICS",
    "EpisodeResult",
    "EvalReport",
    "PairedReport",
    "Policy",
    "PolicySpec",
    "ZeroResidual",
    "base_policy",
    "baseline",
    "baseline_env_kwargs",
    "comparison_env_kwargs",
    "episode_env_kwargs",
    "equal_time_pose_rms",
    "evaluate",
    "evaluate_paired",
    "format_paired",
    "format_report",
    "merge_env_kwargs",
    "model_policy",
    "paired_differences",
    "resolve_policy",
    "run_episode",
    "unpaired_runs",
    "with_env_kwargs",
]
