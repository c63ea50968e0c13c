"""Model selection on held-out validation episodes during training.

PPO's deterministic policy does not improve monotonically: on this env consecutive 100k-step
checkpoints of one run differ by more than their noise (a checkpoint can crash twice as often as
the one before). :class:`ValidationCallback` therefore evaluates the deterministic policy every
``every`` timesteps on a fixed set of **validation** episodes and keeps the best model, the
classic early-stopping / model-selection protocol (SB3's ``EvalCallback`` does the same; here it
runs the project's own episode loop, :func:`agents.evaluate.evaluate`, so the metrics are the
evaluation's):

* **Seeds.** Validation episodes use seeds ``validation_seed, validation_seed + 1, ...``
  (default 100,000): disjoint from the training envs (seeded ``seed + k`` once, then run on)
  and from the project's evaluation seeds (1000 onwards), so selecting on them does not bias the
  final evaluation.
* **Score** (``select``). ``"return"`` (the default): the mean episode return under the run's
  reward (the env's terms and weights, no training-only shaping). ``"goals"``: the exploration
  goals against the greedy explorer on the same validation episodes (issue 13): a model is
  *eligible* when it finds at least greedy's mean landmarks, crashes at most as often, and its
  mean RMS pose error is at most :data:`POSE_RATIO_GOAL` times greedy's; an eligible model beats
  every ineligible one, eligible models rank by the mean paired difference of the RMS pose error
  over equal driving time (:func:`agents.evaluate.equal_time_pose_rms`, policy - greedy, lower is
  better), ineligible ones by return. Why: the return rewards driving on, and in every residual
  run so far the later, higher-return checkpoints found more landmarks with a *worse* pose error
  (``docs/results/exploration/``), so selecting on return alone selects against the pose goals.
  Greedy's episodes are run once, at the first validation (about as long as one validation).
  Ties go to the earlier model. The final model is scored too, so it is kept when it is best.
* **Files.** ``DIR/validation.csv`` (timesteps, mean return, landmarks, collisions, mean RMS pose
  error, and with ``"goals"`` the equal-time difference and eligibility, of every evaluation;
  greedy's figures in ``DIR/validation_greedy.json``) and ``DIR/best/model.zip`` (the best
  model so far).

The env of the validation episodes is built like the evaluation's (the run's env arguments and
:meth:`agents.train.TrainConfig.wrapper`), in this process, one episode after another.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.evaluate import (
    EvalReport,
    PolicySpec,
    baseline,
    baseline_env_kwargs,
    equal_time_pose_rms,
    evaluate,
)

if TYPE_CHECKING:
    from agents.train import TrainConfig

#: Columns of ``validation.csv``.
COLUMNS: tuple[str, ...] = (
    "timesteps", "return", "landmarks", "collisions", "pose_rms", "equal_time_vs_greedy",
    "eligible",
)
CSV_FILE = "validation.csv"
GREEDY_FILE = "validation_greedy.json"
BEST_DIR = "best"
#: Model-selection rules (see the module docstring).
SELECT_RULES: tuple[str, ...] = ("return", "goals")
#: Issue 13's bound on the RMS pose error relative to greedy's (``select="goals"``).
POSE_RATIO_GOAL = 1.25


@dataclass(frozen=True)
class ValidationScore:
    """One validation: mean return, landmarks, collision count and mean RMS pose error [m];
    with ``select="goals"`` also the mean paired equal-time RMS pose error difference against
    greedy [m] and whether the model meets the other goals (NaN / ``None`` otherwise)."""

    timesteps: int
    ret: float
    landmarks: float
    collisions: int
    pose_rms: float
    equal_time_vs_greedy: float = math.nan
    eligible: bool | None = None

    def rank(self, select: str) -> tuple[float, float]:
        """Sort key under ``select`` (larger is better)."""
        if select == "return":
            return (0.0, self.ret)
        if self.eligible:
            return (1.0, -self.equal_time_vs_greedy)
        return (0.0, self.ret)


@dataclass(frozen=True)
class GreedyReference:
    """Greedy's figures on the validation episodes (``select="goals"``)."""

    report: EvalReport
    landmarks: float
    collisions: int
    pose_rms: float

    @classmethod
    def of(cls, report: EvalReport) -> GreedyReference:
        return cls(
            report=report,
            landmarks=float(np.mean(report.values("landmarks"))),
            collisions=int(np.sum(report.values("collided"))),
            pose_rms=_mean_pose(report),
        )


def _mean_pose(rep: EvalReport) -> float:
    pose = rep.values("pose_rms")
    return float(np.nanmean(pose)) if np.isfinite(pose).any() else math.nan


class ValidationCallback(BaseCallback):
    """Validates the deterministic policy every ``every`` timesteps and keeps the best model.

    Args:
        config: the run's :class:`~agents.train.TrainConfig` (env arguments and wrapper).
        out_dir: the run directory (``validation.csv`` and ``best/model.zip`` go there).
        every: timesteps between validations (``>= 1``).
        episodes: validation episodes per evaluation (``>= 1``).
        seed: first validation episode seed.
        select: the model-selection rule, one of :data:`SELECT_RULES`.
    """

    def __init__(
        self, config: TrainConfig, out_dir: str | Path, every: int, episodes: int, seed: int,
        select: str = "return",
    ) -> None:
        super().__init__()
        for name, v in (("every", every), ("episodes", episodes)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if select not in SELECT_RULES:
            raise ValueError(f"select: unknown {select!r}; valid: {', '.join(SELECT_RULES)}")
        self.select = select
        self.greedy: GreedyReference | None = None
        self.config = config
        self.out_dir = Path(out_dir)
        self.every = int(every)
        self.episodes = int(episodes)
        self.seed = int(seed)
        self.scores: list[ValidationScore] = []
        self._updates_at_last: int | None = None  # the model's gradient updates at the last one
        self.best: ValidationScore | None = None
        self._next = self.every

    @property
    def best_path(self) -> Path:
        """``DIR/best/model.zip``."""
        return self.out_dir / BEST_DIR / "model.zip"

    def _spec(self) -> PolicySpec:
        model = self.model

        def factory(env: Any, seed: int) -> Any:
            return model

        return PolicySpec(
            name="validation",
            factory=factory,
            env_kwargs=self.config.resolved_env_kwargs(),
            wrapper=self.config.wrapper(),
        )

    def greedy_reference(self) -> GreedyReference:
        """Greedy's episodes on the validation seeds and env (run once, then kept)."""
        if self.greedy is None:
            kw = baseline_env_kwargs(self.config.resolved_env_kwargs())
            rep = evaluate(baseline("greedy"), episodes=self.episodes, seed=self.seed,
                           env_kwargs=kw)
            self.greedy = GreedyReference.of(rep)
            self.out_dir.mkdir(parents=True, exist_ok=True)
            doc = {"episodes": self.episodes, "seed": self.seed,
                   "landmarks": self.greedy.landmarks, "collisions": self.greedy.collisions,
                   "pose_rms": self.greedy.pose_rms}
            tmp = self.out_dir / (GREEDY_FILE + ".tmp")
            tmp.write_text(json.dumps(doc, indent=2) + "\n")
            tmp.replace(self.out_dir / GREEDY_FILE)
        return self.greedy

    def score(self, rep: EvalReport, timesteps: int) -> ValidationScore:
        """The :class:`ValidationScore` of a validation report (greedy's run first if needed)."""
        pose = _mean_pose(rep)
        et, eligible = math.nan, None
        if self.select == "goals":
            g = self.greedy_reference()
            ra, rb, _ = equal_time_pose_rms(rep, g.report)
            et = float(np.mean(ra - rb))
            landmarks = float(np.mean(rep.values("landmarks")))
            collisions = int(np.sum(rep.values("collided")))
            eligible = bool(
                landmarks >= g.landmarks
                and collisions <= g.collisions
                and pose <= POSE_RATIO_GOAL * g.pose_rms
                and math.isfinite(et)
            )
        return ValidationScore(
            timesteps=int(timesteps),
            ret=float(np.mean(rep.values("ret"))),
            landmarks=float(np.mean(rep.values("landmarks"))),
            collisions=int(np.sum(rep.values("collided"))),
            pose_rms=pose,
            equal_time_vs_greedy=et,
            eligible=eligible,
        )

    def validate_now(self) -> ValidationScore:
        """Evaluate the current model, record it, and save it if it is the best so far."""
        rep = evaluate(self._spec(), episodes=self.episodes, seed=self.seed)
        score = self.score(rep, int(self.model.num_timesteps))
        self.scores.append(score)
        self._updates_at_last = getattr(self.model, "_n_updates", None)
        if self.best is None or score.rank(self.select) > self.best.rank(self.select):
            self.best = score
            self.best_path.parent.mkdir(parents=True, exist_ok=True)
            self.model.save(self.best_path)
        self._write_csv()
        if self.verbose or self.config.verbose:
            print(
                f"validation at {score.timesteps} timesteps: return {score.ret:.2f}, "
                f"landmarks {score.landmarks:.1f}, collisions {score.collisions}/{self.episodes}"
                f", equal-time pose vs greedy {score.equal_time_vs_greedy:+.3f} m"
                f" (best: {self.best.ret:.2f} at {self.best.timesteps})",
                flush=True,
            )
        return score

    def validate_final(self) -> ValidationScore:
        """The final model's score: the last validation's when no gradient update happened
        since (a run stopped by its time limit just after a validation), else a new one."""
        n = getattr(self.model, "_n_updates", None)
        if self.scores and n is not None and n == self._updates_at_last:
            return self.scores[-1]
        return self.validate_now()

    def _write_csv(self) -> None:
        tmp = self.out_dir / (CSV_FILE + ".tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for s in self.scores:
                w.writerow([
                    s.timesteps, s.ret, s.landmarks, s.collisions, s.pose_rms,
                    s.equal_time_vs_greedy, "" if s.eligible is None else int(s.eligible),
                ])
        tmp.replace(self.out_dir / CSV_FILE)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.every + 1) * self.every
            self.validate_now()
        return True


__all__ = [
    "COLUMNS",
    "CSV_FILE",
    "GREEDY_FILE",
    "POSE_RATIO_GOAL",
    "SELECT_RULES",
    "GreedyReference",
    "ValidationCallback",
    "ValidationScore",
]
