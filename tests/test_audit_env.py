"""Audit of the env's input checks, the vector env's failed resets and the safe model loader.

Each test pins a bug found in an audit: bad input that was accepted silently, raised an error
that did not say what was wrong, or left an env in an inconsistent state; hostile model zips
and configs whose errors escaped the loader's ``ValueError`` naming the file.
"""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

import grr_env  # noqa: F401
from agents.native_vec import NativeVecEnv
from agents.safe_load import (
    MAX_DATA_BYTES,
    check_state,
    read_plain_data,
    read_policy_state,
    safe_load,
)
from agents.train import TrainConfig, build_model, load_model, read_run_config
from grr_env.env import GRRSlamEnv
from grr_env.vector_env import GRRSlamVectorEnv

torch.set_num_threads(1)

SMALL: dict[str, Any] = {"n_particles": 4, "config": {"max_steps": 20}}


# ----------------------------------------------------------------------------- env input


@pytest.mark.parametrize("action", [np.array([1j, 0.0]), ["0.5", "0.1"], [[0.1], 0.2]])
def test_actions_that_are_not_real_numbers_raise(action: Any) -> None:
    """Complex actions were truncated to their real part (a warning only), strings parsed as
    numbers, ragged lists gave numpy's message without the argument's name."""
    env = GRRSlamEnv(n_particles=4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action: expected .*real numbers"):
        env.step(action)
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4)
    v.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions: expected .*real numbers"):
        v.step([action, action])
    v.step(np.zeros((2, 2), dtype=np.float32))  # still usable


def test_world_and_resampler_of_a_wrong_type_are_named() -> None:
    with pytest.raises(TypeError, match=r"^world: expected a world name"):
        GRRSlamEnv(world=3)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^world: expected a world name"):
        GRRSlamEnv(world=None)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^resampler: expected a scheme name"):
        GRRSlamEnv(resampler=3)  # type: ignore[arg-type]


def test_sim_and_random_world_errors_name_the_config_key() -> None:
    with pytest.raises(ValueError, match=r"^config\['sim'\]: dt: expected a finite number > 0"):
        GRRSlamEnv(config={"sim": {"dt": -1.0}})
    with pytest.raises(ValueError, match=r"^config\['sim'\]: unknown SimConfig field"):
        GRRSlamEnv(config={"sim": {"bogus": 1}})
    with pytest.raises(TypeError, match=r"^config\['random_world'\]: "):
        GRRSlamEnv(world="random", config={"random_world": {"size_range": "ab"}})
    with pytest.raises(TypeError, match=r"^config\['random_world'\]: .*bogus"):
        GRRSlamEnv(world="random", config={"random_world": {"bogus": 1}})


# ----------------------------------------------------------------------------- vector env


def test_vector_env_failed_reset_needs_a_full_reset() -> None:
    """A start pose refused for sub-env 2 used to leave sub-envs 0 and 1 reset and sub-env 2
    mid-episode, with stale reward state, and ``step`` carried on."""
    v = GRRSlamVectorEnv(num_envs=3, n_particles=4)
    v.reset(seed=0)
    for _ in range(3):
        v.step(np.zeros((3, 2)))
    w = v.worlds[0]
    start = w.start_pose("lap")
    bad = np.array([start, start, [w.walls[0, 0], w.walls[0, 1], 0.0]])
    with pytest.raises(ValueError, match="from a wall"):
        v.reset(seed=10, options={"start_pose": bad})
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        v.step(np.zeros((3, 2)))
    with pytest.raises(RuntimeError, match="must reset every sub-env"):
        v.reset(options={"reset_mask": np.array([False, False, True])})
    # a full reset restores the batch: equal to a fresh one
    obs, _ = v.reset(seed=10)
    fresh = GRRSlamVectorEnv(num_envs=3, n_particles=4)
    obs_f, _ = fresh.reset(seed=10)
    a = np.full((3, 2), 0.3)
    for key in obs:
        np.testing.assert_array_equal(obs[key], obs_f[key])
    out, out_f = v.step(a), fresh.step(a)
    np.testing.assert_array_equal(out[1], out_f[1])
    for key in out[0]:
        np.testing.assert_array_equal(out[0][key], out_f[0][key])


def test_vector_reset_options_must_be_a_mapping() -> None:
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4)
    with pytest.raises(TypeError, match="reset options: expected a mapping"):
        v.reset(options=[("start_pose", (10.0, 10.75, 0.0))])  # type: ignore[arg-type]


def test_sb3_adapter_passes_set_options_to_the_reset() -> None:
    """``VecEnv.set_options`` was dropped: the next reset used the route's start."""
    venv = GRRSlamVectorEnv(num_envs=2, n_particles=4, autoreset_mode=AutoresetMode.SAME_STEP)
    native = NativeVecEnv(venv, seed=0)
    pose = np.array([10.5, 10.75, 0.25])
    native.set_options({"start_pose": pose})
    obs = native.reset()
    np.testing.assert_allclose(obs["pose"], np.tile(pose, (2, 1)).astype(np.float32))
    np.testing.assert_allclose(venv.true_poses, np.tile(pose, (2, 1)))
    obs = native.reset()  # options apply once (SB3's convention)
    np.testing.assert_allclose(obs["pose"][0], [10.0, 10.75, 0.0])
    native.set_options([{"start_pose": pose}, {}])
    with pytest.raises(ValueError, match=r"'start_pose' is set for some sub-envs but not for"):
        native.reset()


# ----------------------------------------------------------------------------- safe loader


def _zip(path: Path, entries: dict[str, bytes], method: int = zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return path


def _tensors(**state: torch.Tensor) -> bytes:
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


def _with_inner(policy: bytes, replace: dict[str, bytes]) -> bytes:
    """The torch zip ``policy`` with members whose name ends with a key of ``replace``
    replaced."""
    inner = zipfile.ZipFile(io.BytesIO(policy))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in inner.namelist():
            new = next((v for k, v in replace.items() if name.endswith(k)), None)
            z.writestr(name, inner.read(name) if new is None else new)
    return buf.getvalue()


def test_malformed_policy_pickle_is_a_value_error(tmp_path: Path) -> None:
    """torch's restricted unpickler raises KeyError, IndexError, struct.error... on malformed
    streams; those escaped as themselves."""
    good = _tensors(w=torch.zeros(3))
    bad_memo = b"\x80\x02h\x05."  # BINGET of a memo slot never set: KeyError
    for i, raw in enumerate([bad_memo, _with_inner(good, {"data.pkl": bad_memo})]):
        path = _zip(tmp_path / f"m{i}.zip", {"policy.pth": raw})
        with pytest.raises(ValueError, match=rf"m{i}\.zip: 'policy\.pth' is not a plain tensor"):
            read_policy_state(path)


def test_corrupt_compressed_members_are_value_errors(tmp_path: Path) -> None:
    """A corrupt deflate or LZMA stream raised zlib.error / LZMAError."""
    good = _tensors(w=torch.arange(64, dtype=torch.float32))
    for method in (zipfile.ZIP_DEFLATED, zipfile.ZIP_LZMA):
        path = _zip(tmp_path / f"c{method}.zip", {"policy.pth": good}, method)
        raw = bytearray(path.read_bytes())
        at = raw.find(b"policy.pth") + len("policy.pth") + 16
        raw[at : at + 40] = bytes(b ^ 0xFF for b in raw[at : at + 40])
        path.write_bytes(bytes(raw))
        with pytest.raises(ValueError, match=rf"c{method}\.zip: cannot read 'policy\.pth'"):
            read_policy_state(path)


def test_data_entry_deeply_nested_or_too_large_is_skipped(tmp_path: Path) -> None:
    """``data`` nested 100,000 deep raised RecursionError; an entry of up to 1 GiB was read
    into memory and parsed."""
    policy = _tensors(w=torch.zeros(3))
    deep = _zip(tmp_path / "deep.zip", {"policy.pth": policy, "data": b"[" * 100_000})
    assert read_plain_data(deep) == {}
    pad = " " * (MAX_DATA_BYTES + 1)
    big = json.dumps({"num_timesteps": 5, "pad": pad}).encode()
    path = _zip(tmp_path / "big.zip", {"policy.pth": policy, "data": big}, zipfile.ZIP_DEFLATED)
    assert read_plain_data(path) == {}
    small = _zip(tmp_path / "small.zip", {"data": json.dumps({"num_timesteps": 5}).encode()})
    assert read_plain_data(small) == {"num_timesteps": 5}


def test_weights_of_another_dtype_or_layout_are_refused(tmp_path: Path) -> None:
    """Complex weights were cast to real (the imaginary part dropped), sparse ones passed the
    key and shape checks."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = TrainConfig(algo="ppo", n_envs=1, env_kwargs=dict(SMALL), net_arch=[4])
    model = build_model(cfg, DummyVecEnv([cfg.make_single_env]))
    state = {k: v.clone() for k, v in model.policy.state_dict().items()}
    key = next(k for k, v in state.items() if v.is_floating_point() and v.dim() == 1)
    check_state(model, state, tmp_path / "m.zip")  # the model's own weights fit
    for bad in (state[key].to(torch.complex64), state[key].to_sparse()):
        with pytest.raises(ValueError, match=rf"m\.zip: .*dtype or layout: {key}"):
            check_state(model, {**state, key: bad}, tmp_path / "m.zip")


def _run(tmp_path: Path, train: dict[str, Any], policy: bytes) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": train}))
    _zip(run / "model.zip", {"policy.pth": policy})
    return run


def test_a_huge_net_arch_is_refused_before_it_is_allocated(tmp_path: Path) -> None:
    """``net_arch [10**9]`` in a config beside a small file made torch try to allocate it."""
    cfg = TrainConfig(algo="ppo", n_envs=1, env_kwargs=dict(SMALL), net_arch=[10**9])
    path = _zip(tmp_path / "m.zip", {"policy.pth": _tensors(w=torch.zeros(100))})
    with pytest.raises(ValueError, match=r"m\.zip: .*need at least 1000000000 weights.*holds 100"):
        safe_load(path, cfg)


@pytest.mark.parametrize(
    ("train", "match"),
    [
        ({"algo_kwargs": {"policy_kwargs": "x"}}, "cannot rebuild the network"),
        ({"algo_kwargs": {"learning_rate": "x"}}, "cannot rebuild the network"),
        ({"env_kwargs": {"n_particles": "5"}}, "cannot make the env"),
    ],
)
def test_config_values_of_a_wrong_type_name_the_model_file(
    tmp_path: Path, train: dict[str, Any], match: str
) -> None:
    """These escaped as TypeError / AssertionError from SB3 or gym.make, naming no file."""
    doc = {"algo": "ppo", "n_envs": 1, "env_kwargs": dict(SMALL), "net_arch": [4], **train}
    run = _run(tmp_path, doc, _tensors(w=torch.zeros(10_000)))
    with pytest.raises(ValueError, match=rf"run/model\.zip: {match}"):
        load_model(run)


@pytest.mark.parametrize("raw", [b"\xff\xfe{", b"[" * 100_000 + b"]" * 100_000])
def test_unreadable_config_json_names_the_file(tmp_path: Path, raw: bytes) -> None:
    """Not UTF-8: a UnicodeDecodeError naming no file; nested too deeply: RecursionError."""
    (tmp_path / "config.json").write_bytes(raw)
    with pytest.raises(ValueError, match=r"config\.json: not valid JSON"):
        read_run_config(tmp_path / "model.zip")


def test_no_payload_runs_from_hostile_entries(tmp_path: Path) -> None:
    """Pickle payloads anywhere in the zip, and a path-traversal member, are never run or
    written; with a malformed policy the error says so (and the payload stays unrun)."""
    sentinel = tmp_path / "pwned"

    class _Payload:
        def __reduce__(self) -> tuple[Any, tuple[str]]:
            return (exec, (f"open({str(sentinel)!r}, 'w').write('x')",))

    payload = pickle.dumps(_Payload())
    entries = {
        "policy.pth": _with_inner(_tensors(w=torch.zeros(3)), {"data.pkl": payload}),
        "data": payload,
        "policy.optimizer.pth": payload,
        "pytorch_variables.pth": payload,
        "../escaped": b"x",
    }
    path = _zip(tmp_path / "hostile.zip", entries, zipfile.ZIP_DEFLATED)
    with pytest.raises(ValueError, match=r"hostile\.zip: 'policy\.pth' is not a plain tensor"):
        read_policy_state(path)
    assert read_plain_data(path) == {}
    # a corrupt deflate stream for the data entry: skipped, not an escaping zlib.error
    raw = bytearray(path.read_bytes())
    zinfo = zipfile.ZipFile(path).getinfo("data")
    start = zinfo.header_offset + 30 + len(zinfo.filename) + len(zinfo.extra)
    assert zinfo.compress_size > 8
    raw[start : start + 8] = b"\xff" * 8  # a reserved deflate block type
    path.write_bytes(bytes(raw))
    assert read_plain_data(path) == {}
    assert not sentinel.exists()
    assert not (tmp_path.parent / "escaped").exists()


# ----------------------------------------------------------------- a filter that raises mid-step


@pytest.fixture
def failing_scheme() -> Any:
    """A registered plugin resampler that works twice, then raises (a buggy user scheme)."""
    import filters
    from filters import registry

    calls = [0]

    def fails_on_third_call(weights: Any, rng: Any, poses: Any = None) -> Any:
        calls[0] += 1
        if calls[0] == 3:
            raise RuntimeError("scheme broke")
        return np.arange(np.asarray(weights).shape[0])

    filters.register_resampler("fails_on_third_call", fails_on_third_call)
    try:
        yield "fails_on_third_call"
    finally:
        registry.unregister_resampler("fails_on_third_call")


def test_an_env_whose_filter_raised_mid_step_must_be_reset(failing_scheme: str) -> None:
    """The robot had moved when the filter raised: stepping on would pair a moved robot with
    an old belief, so the env refuses until reset."""
    env = GRRSlamEnv(resampler=failing_scheme, **SMALL)
    env.reset(seed=0)
    env.step(np.zeros(2))
    env.step(np.zeros(2))
    with pytest.raises(RuntimeError, match="scheme broke"):
        env.step(np.zeros(2))
    with pytest.raises(RuntimeError, match=r"the filter raised RuntimeError.*call reset"):
        env.step(np.zeros(2))
    env.reset(seed=1)  # a new episode runs (the scheme's fourth call onwards works)
    env.step(np.zeros(2))


def test_a_vector_env_whose_filters_raised_mid_step_must_be_reset(failing_scheme: str) -> None:
    venv = GRRSlamVectorEnv(num_envs=2, resampler=failing_scheme, **SMALL)
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2)))  # calls 1 and 2
    with pytest.raises(RuntimeError, match="scheme broke"):
        venv.step(np.zeros((2, 2)))  # call 3
    with pytest.raises(RuntimeError, match="call reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=1)
    venv.step(np.zeros((2, 2)))
