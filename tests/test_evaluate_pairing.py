"""A policy compared with the greedy explorer meets greedy's worlds and noise (issue 13, round 15).

Until round 15 the exploration harness (``examples/evaluate_exploration.py``) passed a model's env
arguments, with the training ``config["random_world"]`` dropped, as :func:`agents.evaluate.
evaluate`'s ``env_kwargs``; those are merged over the model's own, so the dropped key came back,
and every model ran on mirrored random worlds (other worlds, other noise) while greedy ran on the
default ones. These tests pin the fix: a policy that is greedy (a residual of zero on the
explorer) run the harness's way gives greedy's episodes step for step, and the old way does not.
"""

from __future__ import annotations

import copy
import importlib.util
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agents.evaluate import (
    PolicySpec,
    baseline_env_kwargs,
    comparison_env_kwargs,
    episode_env_kwargs,
    evaluate,
    merge_env_kwargs,
    resolve_policy,
    with_env_kwargs,
)
from agents.residual import GreedyResidual

ROOT = Path(__file__).resolve().parents[1]
SEED = 4242
#: Short episodes keep the test fast; the pairing is decided in the first steps.
MAX_STEPS = 120

#: A model's env arguments as training leaves them: egocentric observation with the proximity
#: ring, and mirrored training worlds (always mirrored here, so the old path cannot match by
#: chance).
MODEL_KW: dict[str, Any] = {
    "world": "random",
    "config": {
        "observation": "egocentric",
        "egocentric": {"n_proximity": 16},
        "random_world": {"mirror_probability": 1.0},
        "max_steps": MAX_STEPS,
    },
}


class _Zero:
    """A residual policy that never corrects the explorer: the agent is greedy."""

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]:
        return np.zeros(2, dtype=np.float32), state


def _zero_residual_spec() -> PolicySpec:
    return PolicySpec(
        name="zero-residual",
        factory=lambda env, seed: _Zero(),
        env_kwargs=copy.deepcopy(MODEL_KW),
        wrapper=lambda env: GreedyResidual(env, scale=0.5),
    )


def _errors(report: Any) -> list[tuple[float, ...]]:
    return [e.pose_errors for e in report.episodes]


def test_comparison_env_kwargs_drops_the_training_worlds_and_copies() -> None:
    kw = comparison_env_kwargs(MODEL_KW, "paper")
    assert kw["world"] == "paper"
    assert "random_world" not in kw["config"]
    assert kw["config"]["egocentric"] == {"n_proximity": 16}
    assert MODEL_KW["config"]["random_world"] == {"mirror_probability": 1.0}  # input untouched
    kw["config"]["egocentric"]["n_proximity"] = 3
    assert MODEL_KW["config"]["egocentric"]["n_proximity"] == 16


def test_merge_cannot_remove_a_key_but_with_env_kwargs_replaces() -> None:
    spec = _zero_residual_spec()
    kw = comparison_env_kwargs(spec.env_kwargs, "random")
    merged = merge_env_kwargs(spec.env_kwargs, kw)
    assert merged["config"]["random_world"] == {"mirror_probability": 1.0}
    replaced = with_env_kwargs(spec, kw)
    assert replaced.env_kwargs == kw
    assert replaced.env_kwargs is not kw
    assert spec.env_kwargs == MODEL_KW  # the spec itself is not changed


def test_a_greedy_policy_run_for_comparison_meets_greedys_episodes() -> None:
    spec = _zero_residual_spec()
    kw = comparison_env_kwargs(spec.env_kwargs, "random")
    greedy = evaluate(resolve_policy("greedy"), 3, SEED, env_kwargs=baseline_env_kwargs(kw))
    paired = evaluate(with_env_kwargs(spec, kw), 3, SEED)
    assert paired.env_kwargs == kw
    assert _errors(paired) == _errors(greedy)
    assert [e.landmarks for e in paired.episodes] == [e.landmarks for e in greedy.episodes]
    # the pre-round-15 way: the training worlds come back through the merge
    old = evaluate(spec, 3, SEED, env_kwargs=kw)
    assert old.env_kwargs["config"]["random_world"] == {"mirror_probability": 1.0}
    assert all(a[:5] != b[:5] for a, b in zip(_errors(old), _errors(greedy), strict=True))


def _pool_script() -> Any:
    """``examples/pool_exploration.py`` as a module (a fresh copy per call)."""
    path = ROOT / "examples" / "pool_exploration.py"
    spec = importlib.util.spec_from_file_location("_pool_exploration", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _harness() -> Any:
    path = ROOT / "examples" / "evaluate_exploration.py"
    spec = importlib.util.spec_from_file_location("_evaluate_exploration", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("world", ["random", "paper"])
def test_the_harness_runs_the_reflex_on_greedys_env(world: str, tmp_path: Path) -> None:
    """The harness's reflex job (a policy with the model's env arguments and the proximity ring)
    and its greedy job differ only in the observation, and start on the same steps."""
    h = _harness()
    h._init(str(ROOT / "agents" / "pretrained" / "exploration"), str(tmp_path))
    seed = 27000  # a start far from walls: the reflex passes greedy's first actions through
    reflex = h._job((f"{world}/reflex", "reflex", world, 1, seed, None))
    greedy = h._job((f"{world}/greedy", "greedy", world, 1, seed, None))
    rk, gk = copy.deepcopy(reflex["env_kwargs"]), copy.deepcopy(greedy["env_kwargs"])
    assert "random_world" not in rk["config"]
    for k in (rk, gk):
        k["config"].pop("observation")
        k["config"].pop("egocentric", None)
    assert rk == gk
    assert reflex["pose_errors"][0][:5] == greedy["pose_errors"][0][:5]
    # cached under the pairing version: a rerun reads the same result back
    again = h._job((f"{world}/reflex", "reflex", world, 1, seed, None))
    assert again["episodes"] == reflex["episodes"]


def test_episode_env_kwargs_keeps_what_decides_the_episode() -> None:
    kw = comparison_env_kwargs(MODEL_KW, "random")
    assert episode_env_kwargs(kw, drop_observation=True) == episode_env_kwargs(
        baseline_env_kwargs(kw), drop_observation=True
    )
    assert episode_env_kwargs(MODEL_KW) != episode_env_kwargs(kw)  # mirrored training worlds
    paper = {**copy.deepcopy(MODEL_KW), "world": "paper"}
    assert "random_world" not in episode_env_kwargs(paper)["config"]  # unused off random worlds
    assert episode_env_kwargs(kw, True) != episode_env_kwargs({**kw, "resampler": "grr"}, True)


def test_the_harness_runs_a_model_on_greedys_episodes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The model branch of the harness (where the bug was): a zero-residual "model" trained on
    mirrored worlds meets greedy's episodes step for step, and a cache file written under the
    pre-round-15 key is not read back."""
    import json

    import agents.evaluate as ev

    h = _harness()
    h._init("zero-model", str(tmp_path))
    monkeypatch.setattr(ev, "model_policy", lambda path: _zero_residual_spec())
    monkeypatch.setattr(h, "_model_digest", lambda path: "0" * 40)
    monkeypatch.setattr(h, "_model_env_kwargs", lambda path: copy.deepcopy(MODEL_KW))
    # a stale unpaired result under the old key (no "pairing" field) must not be reused
    old_key = {"policy": "model " + "0" * 40, "env_kwargs": comparison_env_kwargs(MODEL_KW,
               "random"), "episodes": 2, "seed": SEED, "version": None}
    import hashlib

    digest = hashlib.sha1(json.dumps(old_key, sort_keys=True).encode()).hexdigest()
    stale = {"label": "random/policy", "episodes": [], "pose_errors": [], "env_kwargs": {},
             "seconds": -1.0}
    (tmp_path / f"random_policy_{SEED}_2_{digest[:12]}.json").write_text(
        json.dumps({"key": old_key, "result": stale})
    )
    pol = h._job(("random/policy", "zero-model", "random", 2, SEED, None))
    gr = h._job(("random/greedy", "greedy", "random", 2, SEED, None))
    assert pol["seconds"] >= 0
    assert pol["pose_errors"] == gr["pose_errors"]
    h._check_pairs({"random/policy": pol, "random/greedy": gr})  # does not raise
    cached = [json.loads(f.read_text()) for f in tmp_path.glob("random_policy_*.json")]
    assert sorted(d["key"].get("pairing", 0) for d in cached) == [0, h.PAIRING_VERSION]


def test_the_pool_refuses_unpaired_sets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    pool = _pool_script()
    kw = comparison_env_kwargs(MODEL_KW, "random")
    runs = {
        "random/policy": {"env_kwargs": MODEL_KW, "episodes": []},  # the old harness's record
        "random/greedy": {"env_kwargs": baseline_env_kwargs(kw), "episodes": []},
        "paper/policy": {"env_kwargs": comparison_env_kwargs(MODEL_KW, "paper"), "episodes": []},
        "paper/greedy": {"env_kwargs": baseline_env_kwargs(comparison_env_kwargs(MODEL_KW,
                         "paper")), "episodes": []},
    }
    d = tmp_path / "seeds1"
    d.mkdir()
    (d / "results.json").write_text(json.dumps({"summary": {}, "runs": runs}))
    monkeypatch.setattr(sys, "argv", ["pool", str(d), "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="random/policy and random/greedy ran on different"):
        pool.main()


def test_a_null_override_removes_a_key_and_restores_greedys_worlds() -> None:
    """``grr-slam evaluate MODEL --env-config '{"random_world": null}'``: a ``None`` value in
    ``evaluate``'s override removes the model's own setting, at every merge level."""
    base = {"world": "random", "resampler": "grr",
            "config": {"random_world": {"mirror_probability": 1.0}, "reward": {"accuracy": 0.2,
                                                                              "step": 0.0}}}
    out = merge_env_kwargs(base, {"resampler": None, "config": {"random_world": None,
                                                                "reward": {"accuracy": None}}})
    assert out == {"world": "random", "config": {"reward": {"step": 0.0}}}
    spec = _zero_residual_spec()
    rep = evaluate(spec, 2, SEED, env_kwargs={"config": {"random_world": None}})
    assert "random_world" not in rep.env_kwargs["config"]
    greedy = evaluate(resolve_policy("greedy"), 2, SEED,
                      env_kwargs=baseline_env_kwargs(comparison_env_kwargs(MODEL_KW, "random")))
    assert _errors(rep) == _errors(greedy)


def test_the_pool_refuses_sets_of_different_models(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    pool = _pool_script()
    dirs = []
    for i, sha in enumerate(("a" * 40, "b" * 40)):
        d = tmp_path / f"seeds{i}"
        d.mkdir()
        doc = {"model": {"path": f"m{i}", "sha1": sha}, "summary": {}, "runs": {}}
        (d / "results.json").write_text(json.dumps(doc))
        dirs.append(str(d))
    monkeypatch.setattr(sys, "argv", ["pool", *dirs, "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="2 different models"):
        pool.main()


@pytest.mark.parametrize("cruise", [1.0, 0.7])
def test_the_harness_runs_a_runs_base_alone_on_greedys_episodes(
    cruise: float, tmp_path: Path
) -> None:
    """``--base``: a residual run's base controller alone (its config.json only, a zero
    residual) is the explorer with the run's ``base_cruise``: greedy's episodes step for step at
    1, and the slower explorer's at 0.7, on greedy's worlds and noise either way."""
    import json

    from agents.greedy import GreedyExplorer
    from agents.train import TrainConfig

    run = tmp_path / "run"
    run.mkdir()
    cfg = TrainConfig(env_kwargs=copy.deepcopy(MODEL_KW), wall_rays=0, base_policy="greedy",
                      residual_scale=0.5, base_cruise=cruise)  # fmt: skip
    (run / "config.json").write_text(json.dumps({"train": cfg.to_dict()}))
    h = _harness()
    h._init(str(run), str(tmp_path / "cache"))
    base = h._job(("random/base", "base", "random", 2, SEED, None))
    greedy = h._job(("random/greedy", "greedy", "random", 2, SEED, None))
    h._check_pairs({"random/base": base, "random/greedy": greedy})  # does not raise
    slow = PolicySpec(name="slow", factory=lambda env, seed: GreedyExplorer.from_env(
        env, cruise=cruise))  # fmt: skip
    want = evaluate(slow, 2, SEED, env_kwargs=greedy["env_kwargs"])
    assert base["pose_errors"] == [list(e) for e in _errors(want)]
    assert (base["pose_errors"] == greedy["pose_errors"]) == (cruise == 1.0)
    # the cache is keyed by the run's settings: another cruise in the same run is re-run
    other = TrainConfig(**{**cfg.to_dict(), "base_cruise": 0.5})
    (run / "config.json").write_text(json.dumps({"train": other.to_dict(), "status": "done"}))
    again = h._job(("random/base", "base", "random", 2, SEED, None))
    assert again["pose_errors"] != base["pose_errors"]
    # a base run on other episodes than greedy's is named by the pairing check
    from agents.evaluate import unpaired_runs

    moved = {**base, "env_kwargs": {**base["env_kwargs"], "n_particles": 7}}
    assert unpaired_runs({"random/base": moved, "random/greedy": greedy}) == ["random/base"]
    with pytest.raises(ValueError, match="not a residual run"):
        from agents.evaluate import base_policy

        base_policy(tmp_path)


def test_the_pool_pools_a_comparators_equal_time_errors(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``pool_exploration.py`` over sets run with ``--base``: the comparator's rows are pooled
    by seed, and its equal-time differences are those of the concatenated per-episode errors."""
    import json

    pool = _pool_script()
    rng = np.random.default_rng(0)
    dirs, want1, want2 = [], [], []
    for i in range(2):
        runs: dict[str, Any] = {}
        for world in ("random", "paper"):
            kw = comparison_env_kwargs(MODEL_KW, world)
            for who in ("policy", "greedy", "base"):
                eps = [{"seed": 1000 * i + j, "landmarks": float(rng.integers(10, 30)),
                        "collided": bool(rng.integers(2)), "pose_rms": float(rng.random())}
                       for j in range(5)]  # fmt: skip
                runs[f"{world}/{who}"] = {
                    "env_kwargs": baseline_env_kwargs(kw) if who == "greedy" else kw,
                    "episodes": eps,
                }
        et = {k: rng.random(5).tolist() for k in ("p1", "b1", "b2", "g2", "p", "g")}
        want1 += list(np.subtract(et["p1"], et["b1"]))
        want2 += list(np.subtract(et["b2"], et["g2"]))
        summary = {"random": {"equal_time_pose_rms": {"policy": et["p"], "greedy": et["g"]}},
                   "base": {"random": {"equal_time_pose_rms": {
                       "policy_vs_base": {"policy": et["p1"], "base": et["b1"]},
                       "base_vs_greedy": {"base": et["b2"], "greedy": et["g2"]}}}}}
        d = tmp_path / f"seeds{i}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({"summary": summary, "runs": runs}))
        dirs.append(str(d))
    monkeypatch.setattr(sys, "argv", ["pool", *dirs, "--out", str(tmp_path / "out")])
    pool.main()
    res = json.loads((tmp_path / "out" / "pooled.json").read_text())
    et = res["base"]["random"]["equal_time_pose_rms"]
    assert et["policy_vs_base"]["diff"] == pytest.approx(np.mean(want1))
    assert et["base_vs_greedy"]["diff"] == pytest.approx(np.mean(want2))
    assert res["base"]["random"]["collisions"] == sum(
        e["collided"] for d in dirs
        for e in json.loads((Path(d) / "results.json").read_text())["runs"]["random/base"][
            "episodes"]
    )


def test_the_pool_pools_the_random_policy_without_overwriting_the_world(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every set carries the random policy: the pool reports policy − random per world under
    ``random_policy``, and the random world's goal rows stay under ``random``; sets with the
    filter runs give GRR − RSR under ``filter``."""
    import json

    pool = _pool_script()
    rng = np.random.default_rng(1)
    runs: dict[str, Any] = {}
    for world in ("random", "paper"):
        kw = comparison_env_kwargs(MODEL_KW, world)
        for who in ("policy", "greedy", "random"):
            eps = [{"seed": j, "landmarks": float(rng.integers(2, 30)),
                    "collided": bool(rng.integers(2)), "pose_rms": float(rng.random())}
                   for j in range(6)]  # fmt: skip
            runs[f"{world}/{who}"] = {
                "env_kwargs": kw if who == "policy" else baseline_env_kwargs(kw),
                "episodes": eps,
            }
    for f in ("rsr", "grr"):  # the policy with RSR and GRR belief (--filter-episodes)
        runs[f"filter/{f}"] = {"env_kwargs": {}, "episodes": [
            {"seed": j, "landmarks": 1.0, "collided": False, "pose_rms": float(rng.random())}
            for j in range(4)]}  # fmt: skip
    et = {"policy": rng.random(6).tolist(), "greedy": rng.random(6).tolist()}
    d = tmp_path / "seeds0"
    d.mkdir()
    doc = {"summary": {"random": {"equal_time_pose_rms": et}}, "runs": runs}
    (d / "results.json").write_text(json.dumps(doc))
    monkeypatch.setattr(sys, "argv", ["pool", str(d), "--out", str(tmp_path / "out")])
    pool.main()
    res = json.loads((tmp_path / "out" / "pooled.json").read_text())
    assert res["random"]["episodes"] == 6 and "equal_time_pose_rms" in res["random"]
    for world in ("random", "paper"):
        lm = res["random_policy"][world]["landmarks"]["policy_vs_random"]
        want = np.mean([p["landmarks"] - r["landmarks"] for p, r in zip(
            runs[f"{world}/policy"]["episodes"], runs[f"{world}/random"]["episodes"],
            strict=True)])  # fmt: skip
        assert lm["diff"] == pytest.approx(want)
        assert res["random_policy"][world]["collisions"] == sum(
            e["collided"] for e in runs[f"{world}/random"]["episodes"])
    assert "equal_time_pose_rms" not in res["random_policy"]["random"]
    g, r = ([e["pose_rms"] for e in runs[f"filter/{f}"]["episodes"]] for f in ("grr", "rsr"))
    assert res["filter"]["pose_rms"]["diff"] == pytest.approx(np.mean(np.subtract(g, r)))
    assert "the random policy" in (tmp_path / "out" / "pooled.md").read_text()
