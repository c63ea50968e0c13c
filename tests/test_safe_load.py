"""agents.safe_load: a model file is never unpickled.

Crafted files carry live payloads (a ``__reduce__`` that writes a sentinel file); each test first
shows the payload works when unpickled the ordinary way, then that loading the model through
:func:`agents.train.load_model` (and ``grr-slam evaluate``) leaves the sentinel unwritten.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

import grr_env  # noqa: F401
from agents.safe_load import read_plain_data, read_policy_state
from agents.train import TrainConfig, build_model, load_model, train
from grr_env.cli import main as cli_main

torch.set_num_threads(1)

#: A small, fast env: 10 particles, 40-step episodes.
SMALL: dict[str, Any] = {"n_particles": 10, "config": {"max_steps": 40}}


class _WriteFile:
    """Unpickling this runs ``open(path, "w").write("pwned")``."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (exec, (f"open({self.path!r}, 'w').write('pwned')",))


def _payload(sentinel: Path) -> bytes:
    """A pickle that writes ``sentinel``; checked live on a control path first."""
    control = sentinel.with_name(sentinel.name + ".control")
    pickle.loads(pickle.dumps(_WriteFile(control)))  # the payload really runs code
    assert control.read_text() == "pwned"
    return pickle.dumps(_WriteFile(sentinel))


def _rewrite_zip(src: Path, dst: Path, replace: dict[str, bytes | None]) -> None:
    """Copy the zip ``src`` to ``dst`` with entries replaced (``None``: dropped)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name in replace:
                continue
            zout.writestr(name, zin.read(name))
        for name, data in replace.items():
            if data is not None:
                zout.writestr(name, data)


def _run_dir_copy(trained: Path, dst: Path, **replace: bytes | None) -> Path:
    """A copy of the run directory whose model.zip has ``replace``d entries."""
    dst.mkdir()
    shutil.copy(trained / "config.json", dst / "config.json")
    _rewrite_zip(
        trained / "model.zip",
        dst / "model.zip",
        {k.replace("_", "."): v for k, v in replace.items()},
    )
    return dst


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """A PPO run trained for 256 steps in-process (4 updates), and the in-memory model."""
    out = tmp_path_factory.mktemp("ppo")
    cfg = TrainConfig(
        algo="ppo",
        timesteps=256,
        n_envs=1,
        seed=3,
        env_kwargs=dict(SMALL),
        algo_kwargs={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
        net_arch=[16],
    )
    res = train(cfg, out)
    return out, res.model


def _observations(cfg: TrainConfig, n: int, seed: int) -> list[Any]:
    env = cfg.make_single_env()
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n - 1):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1.0, 1.0, size=env.action_space.shape))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return out


def test_trained_model_loads_with_identical_weights_and_actions(trained: tuple[Path, Any]) -> None:
    out, mem = trained
    model, cfg = load_model(out)
    assert cfg is not None and type(model) is type(mem)
    assert model.num_timesteps == mem.num_timesteps  # a plain field of the data JSON
    for (k, p), (k2, q) in zip(
        model.policy.state_dict().items(), mem.policy.state_dict().items(), strict=True
    ):
        assert k == k2 and torch.equal(p, q), k
    for obs in _observations(cfg, 15, seed=5):
        np.testing.assert_array_equal(
            model.predict(obs, deterministic=True)[0], mem.predict(obs, deterministic=True)[0]
        )
    # ... and an untrained network of the same config gives other actions (the load mattered)
    fresh = build_model(cfg, model.get_env())  # type: ignore[arg-type]
    assert any(
        not torch.equal(p, q)
        for p, q in zip(fresh.policy.parameters(), model.policy.parameters(), strict=True)
    )


def test_serialized_pickle_in_data_is_never_run(
    trained: tuple[Path, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, mem = trained
    sentinel = tmp_path / "pwned.txt"
    data = json.loads(zipfile.ZipFile(out / "model.zip").read("data"))
    evil = {
        ":type:": "<class 'object'>",
        ":serialized:": base64.b64encode(_payload(sentinel)).decode(),
    }
    for key in ("observation_space", "action_space", "policy_class", "lr_schedule"):
        assert ":serialized:" in data[key]  # the entries SB3's load would unpickle
        data[key] = evil
    run = _run_dir_copy(out, tmp_path / "run", data=json.dumps(data).encode())
    model, _ = load_model(run)
    assert not sentinel.exists()
    for p, q in zip(model.policy.parameters(), mem.policy.parameters(), strict=True):
        assert torch.equal(p, q)
    plain = read_plain_data(run / "model.zip")
    assert "observation_space" not in plain and plain["num_timesteps"] == mem.num_timesteps
    for target in (run, run / "model.zip"):
        assert cli_main(["evaluate", str(target), "--episodes", "1", "--quiet"]) == 0
        assert not sentinel.exists()
    capsys.readouterr()


@pytest.mark.filterwarnings("ignore:Detected pickle protocol:UserWarning")
@pytest.mark.parametrize("kind", ["torch_save", "raw_pickle"])
def test_pickle_payload_in_policy_pth_is_refused(
    kind: str, trained: tuple[Path, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, mem = trained
    sentinel = tmp_path / "pwned.txt"
    payload = _payload(sentinel)
    if kind == "torch_save":  # torch's own zip format, a state dict with one evil value
        # torch.save pickles the object's __reduce__ result, so the file holds the payload
        buf = io.BytesIO()
        torch.save({**mem.policy.state_dict(), "evil": _WriteFile(sentinel)}, buf)
        raw = buf.getvalue()
    else:
        raw = payload
    run = _run_dir_copy(out, tmp_path / "run", policy_pth=raw)
    with pytest.raises(ValueError, match=r"model\.zip: 'policy\.pth' is not a plain tensor file"):
        load_model(run)
    assert not sentinel.exists()
    with pytest.raises(SystemExit) as exc:
        cli_main(["evaluate", str(run / "model.zip"), "--episodes", "1"])
    assert exc.value.code == 2
    assert "is not a plain tensor file" in capsys.readouterr().err
    assert not sentinel.exists()


def test_broken_files_are_clear_errors_naming_the_file(
    trained: tuple[Path, Any], tmp_path: Path
) -> None:
    out, mem = trained
    no_policy = _run_dir_copy(out, tmp_path / "a", policy_pth=None)
    with pytest.raises(ValueError, match=r"a/model\.zip: no 'policy\.pth' entry"):
        load_model(no_policy)

    not_zip = tmp_path / "b"
    not_zip.mkdir()
    shutil.copy(out / "config.json", not_zip / "config.json")
    (not_zip / "model.zip").write_text("hello")
    with pytest.raises(ValueError, match=r"b/model\.zip: not a readable SB3 model zip"):
        load_model(not_zip)

    state = dict(mem.policy.state_dict())
    dropped = sorted(state)[0]
    del state[dropped]
    buf = io.BytesIO()
    torch.save(state, buf)
    missing = _run_dir_copy(out, tmp_path / "c", policy_pth=buf.getvalue())
    with pytest.raises(ValueError, match=rf"c/model\.zip: .*do not fit.*missing \['{dropped}'\]"):
        load_model(missing)

    state = dict(mem.policy.state_dict())
    key = next(k for k, v in state.items() if v.is_floating_point() and v.numel() > 1)
    state[key] = state[key].clone()
    state[key].view(-1)[0] = float("nan")
    buf = io.BytesIO()
    torch.save(state, buf)
    nan = _run_dir_copy(out, tmp_path / "d", policy_pth=buf.getvalue())
    with pytest.raises(
        ValueError, match=rf"d/model\.zip: non-finite policy weights in \['{key}'\]"
    ):
        load_model(nan)

    buf = io.BytesIO()
    torch.save([1, 2, 3], buf)
    not_dict = _run_dir_copy(out, tmp_path / "e", policy_pth=buf.getvalue())
    with pytest.raises(ValueError, match="holds a list, expected a state dict"):
        read_policy_state(not_dict / "model.zip")


def test_config_must_validate_and_fit_the_weights(
    trained: tuple[Path, Any], tmp_path: Path
) -> None:
    out, _ = trained
    doc = json.loads((out / "config.json").read_text())
    for i, (field, value, match) in enumerate(
        [
            ("wall_rays", -1, "wall_rays"),
            ("algo", "dqn", "unknown algorithm 'dqn'"),
            ("net_arch", [32], r"do not fit.*file \(16, .*\) vs config \(32, .*\)"),
            ("wall_rays", 8, r"do not fit.*another observation space"),
        ]
    ):
        run = tmp_path / f"r{i}"
        run.mkdir()
        shutil.copy(out / "model.zip", run / "model.zip")
        bad = json.loads(json.dumps(doc))
        bad["train"][field] = value
        (run / "config.json").write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=match) as exc:
            load_model(run)
        assert f"r{i}" in str(exc.value)
    with pytest.raises(ValueError, match=r"config\.json says algo 'ppo', but 'sac' was asked"):
        load_model(out, algo="sac")


def test_model_without_config(tmp_path: Path, trained: tuple[Path, Any]) -> None:
    out, _ = trained
    lone = tmp_path / "lone.zip"
    shutil.copy(out / "model.zip", lone)
    with pytest.raises(ValueError, match=r"no config\.json beside it to rebuild the network"):
        load_model(lone)
    # trained with net_arch [16]: the TrainConfig defaults do not fit, said clearly
    with pytest.raises(ValueError, match="do not fit"):
        load_model(lone, algo="ppo")
    # a model of the default config loads with algo alone
    defaults = TrainConfig(algo="ppo")
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = build_model(defaults, DummyVecEnv([defaults.make_single_env]))
    (tmp_path / "d").mkdir()
    model.save(tmp_path / "d" / "m.zip")
    loaded, cfg = load_model(tmp_path / "d" / "m.zip", algo="ppo")
    assert cfg == defaults  # what the network was rebuilt from
    for p, q in zip(model.policy.parameters(), loaded.policy.parameters(), strict=True):
        assert torch.equal(p, q)
    # the reproduction: `grr-slam evaluate evil.zip --algo ppo`, a lone zip whose data
    # JSON carries a pickle payload
    sentinel = tmp_path / "pwned.txt"
    data = json.loads(zipfile.ZipFile(tmp_path / "d" / "m.zip").read("data"))
    data["observation_space"][":serialized:"] = base64.b64encode(_payload(sentinel)).decode()
    evil = tmp_path / "evil.zip"
    _rewrite_zip(tmp_path / "d" / "m.zip", evil, {"data": json.dumps(data).encode()})
    argv = ["evaluate", str(evil), "--algo", "ppo", "--episodes", "1", "--quiet"]
    assert cli_main([*argv, "--max-steps", "3", "--n-particles", "5"]) == 0
    assert not sentinel.exists()


def test_sac_round_trip(tmp_path: Path) -> None:
    cfg = TrainConfig(
        algo="sac",
        timesteps=8,
        n_envs=1,
        env_kwargs=dict(SMALL),
        algo_kwargs={"buffer_size": 100, "learning_starts": 4, "batch_size": 4},
        net_arch=[8],
    )
    res = train(cfg, tmp_path)
    model, _ = load_model(tmp_path)
    for obs in _observations(cfg, 5, seed=2):
        np.testing.assert_array_equal(
            model.predict(obs, deterministic=True)[0], res.model.predict(obs, deterministic=True)[0]
        )
