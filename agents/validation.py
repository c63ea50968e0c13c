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
* **Score.** The mean episode return under the run's reward (the env's terms and weights, no
  training-only shaping), ties broken by the earlier model. The final model is scored too, so
  it is kept when it is the best.
* **Files.** ``DIR/validation.csv`` (timesteps, mean return, landmarks, collisions, mean RMS pose
  error of every evaluation) and ``DIR/best/model.zip`` (the best model so far).

The env of the validation episodes is built like the evaluation's (the run's env arguments and
:meth:`agents.train.TrainConfig.wrapper`), in this process, one episode after another.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.evaluate import PolicySpec, evaluate

if TYPE_CHECKING:
    from agents.train import TrainConfig

#: Columns of ``validation.csv``.
COLUMNS: tuple[str, ...] = ("timesteps", "return", "landmarks", "collisions", "pose_rms")
CSV_FILE = "validation.csv"
BEST_DIR = "best"


@dataclass(frozen=True)
class ValidationScore:
    """One validation: mean return, landmarks, collision count and mean RMS pose error [m]."""

    timesteps: int
    ret: float
    landmarks: float
    collisions: int
    pose_rms: float


class ValidationCallback(BaseCallback):
    """Validates the deterministic policy every ``every`` timesteps and keeps the best model.

    Args:
        config: the run's :class:`~agents.train.TrainConfig` (env arguments and wrapper).
        out_dir: the run directory (``validation.csv`` and ``best/model.zip`` go there).
        every: timesteps between validations (``>= 1``).
        episodes: validation episodes per evaluation (``>= 1``).
        seed: first validation episode seed.
    """

    def __init__(
        self, config: TrainConfig, out_dir: str | Path, every: int, episodes: int, seed: int
    ) -> None:
        super().__init__()
        for name, v in (("every", every), ("episodes", episodes)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        self.config = config
        self.out_dir = Path(out_dir)
        self.every = int(every)
        self.episodes = int(episodes)
        self.seed = int(seed)
        self.scores: list[ValidationScore] = []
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

    def validate_now(self) -> ValidationScore:
        """Evaluate the current model, record it, and save it if it is the best so far."""
        rep = evaluate(self._spec(), episodes=self.episodes, seed=self.seed)
        pose = rep.values("pose_rms")
        score = ValidationScore(
            timesteps=int(self.model.num_timesteps),
            ret=float(np.mean(rep.values("ret"))),
            landmarks=float(np.mean(rep.values("landmarks"))),
            collisions=int(np.sum(rep.values("collided"))),
            pose_rms=float(np.nanmean(pose)) if np.isfinite(pose).any() else math.nan,
        )
        self.scores.append(score)
        if self.best is None or score.ret > self.best.ret:
            self.best = score
            self.best_path.parent.mkdir(parents=True, exist_ok=True)
            self.model.save(self.best_path)
        self._write_csv()
        if self.verbose or self.config.verbose:
            print(
                f"validation at {score.timesteps} timesteps: return {score.ret:.2f}, "
                f"landmarks {score.landmarks:.1f}, collisions {score.collisions}/{self.episodes}"
                f" (best: {self.best.ret:.2f} at {self.best.timesteps})",
                flush=True,
            )
        return score

    def _write_csv(self) -> None:
        tmp = self.out_dir / (CSV_FILE + ".tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for s in self.scores:
                w.writerow([s.timesteps, s.ret, s.landmarks, s.collisions, s.pose_rms])
        tmp.replace(self.out_dir / CSV_FILE)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.every + 1) * self.every
            self.validate_now()
        return True


__all__ = ["COLUMNS", "CSV_FILE", "ValidationCallback", "ValidationScore"]
