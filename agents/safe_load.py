"""Load a trained SB3 model without unpickling anything from the model file.

Stable-baselines3's ``BaseAlgorithm.load`` unpickles the zip's ``data`` entry (the
``:serialized:`` values: spaces, schedules, the policy class, ...), and pickle runs whatever code
the file's author put there. A model file is therefore as dangerous as a script. This module
never calls SB3's ``load`` and never unpickles:

1. The model is **rebuilt from the project's own description** of the run, the
   :class:`~agents.train.TrainConfig` of its ``config.json``, with the very function training
   uses (:func:`agents.train.build_model`) on the env the run trained on
   (:meth:`~agents.train.TrainConfig.make_single_env`). Whatever algorithm, network or features
   extractor training supports is covered by construction.
2. From the zip, **only the ``policy.pth`` entry** is read, with
   ``torch.load(..., weights_only=True)``: torch's restricted unpickler that accepts tensors,
   containers and numbers and refuses any other global (so a ``__reduce__`` payload raises
   instead of running). Its keys and shapes must match the rebuilt policy's exactly, every
   floating-point tensor must be finite, then ``model.policy.load_state_dict(..., strict=True)``.
3. The ``data`` entry is parsed, if at all, as plain JSON (:func:`read_plain_data`), and only
   its plain fields are used (``num_timesteps``); ``:serialized:`` values are dropped unread.

Not restored (nothing a prediction needs): optimiser states (``policy.optimizer.pth``), SAC's
entropy coefficient (``pytorch_variables.pth``) and the rollout/replay buffers. Continuing to
train a loaded model therefore starts with fresh optimisers.

Every failure is a ``ValueError`` naming the file: not a zip, no ``policy.pth``, a
``policy.pth`` that is not a plain tensor dict (e.g. a pickle payload), keys or shapes that do
not match the configuration, non-finite weights.
"""

from __future__ import annotations

import io
import itertools
import json
import lzma
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

#: The only zip entry whose bytes are deserialised (with ``weights_only=True``).
POLICY_ENTRY: str = "policy.pth"

#: SB3's JSON entry of non-tensor attributes; parsed as plain JSON only.
DATA_ENTRY: str = "data"

#: Largest uncompressed ``policy.pth`` accepted, in bytes (a zip bomb guard; the project's
#: policies are well under 10 MB).
MAX_ENTRY_BYTES: int = 1 << 28

#: Largest uncompressed ``data`` entry read, in bytes (SB3 writes a few kB of JSON; a larger
#: entry is skipped unread, as one that is not JSON).
MAX_DATA_BYTES: int = 1 << 24

#: What reading a damaged zip member can raise: a bad header or CRC, a corrupt deflate, bzip2 or
#: LZMA stream, an unsupported compression method, an encrypted member.
_MEMBER_ERRORS: tuple[type[BaseException], ...] = (
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    OSError,
    EOFError,
    NotImplementedError,
    RuntimeError,
)

#: Marker of a pickled value in SB3's ``data`` JSON.
SERIALIZED_KEY: str = ":serialized:"


def _entry_bytes(
    archive: zipfile.ZipFile, name: str, path: Path, limit: int = MAX_ENTRY_BYTES
) -> bytes:
    """The member's bytes (at most ``limit``: zipfile stops at the declared size and checks the
    CRC, so a header that lies about the size fails instead of inflating further); a damaged or
    too large member is a ``ValueError`` naming ``path``."""
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise ValueError(
            f"{path}: zip entry {name!r} is {info.file_size} bytes uncompressed "
            f"(limit {limit})"
        )
    try:
        return archive.read(info)
    except _MEMBER_ERRORS as exc:
        raise ValueError(f"{path}: cannot read {name!r} ({type(exc).__name__}: {exc})") from exc


def _open_zip(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{path}: not a readable SB3 model zip ({exc})") from exc


def read_policy_state(path: str | Path) -> dict[str, torch.Tensor]:
    """The policy's state dict from ``path`` (an SB3 zip), read with ``weights_only=True``.

    Returns:
        parameter and buffer names to tensors, as saved by SB3 (``model.policy.state_dict()``).

    Raises:
        ValueError: naming ``path``: not a zip, no ``policy.pth``, an entry torch's restricted
            unpickler refuses (any non-tensor global, e.g. a ``__reduce__`` payload), or not a
            mapping of names to tensors.
    """
    p = Path(path)
    with _open_zip(p) as archive:
        if POLICY_ENTRY not in archive.namelist():
            raise ValueError(
                f"{p}: no {POLICY_ENTRY!r} entry in the zip (not an SB3 model file?); "
                f"entries: {', '.join(sorted(archive.namelist())) or 'none'}"
            )
        raw = _entry_bytes(archive, POLICY_ENTRY, p)
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # the restricted unpickler on a malformed stream raises anything:
        # UnpicklingError, RuntimeError, KeyError, IndexError, struct.error, AttributeError...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(
            f"{p}: {POLICY_ENTRY!r} is not a plain tensor file and was not loaded "
            f"(torch weights_only refused it: {first})"
        ) from exc
    if not isinstance(state, Mapping):
        raise ValueError(
            f"{p}: {POLICY_ENTRY!r} holds a {type(state).__name__}, expected a state dict"
        )
    bad = [k for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if bad:
        raise ValueError(f"{p}: {POLICY_ENTRY!r} entries that are not named tensors: {bad[:5]!r}")
    return dict(state)


def read_plain_data(path: str | Path) -> dict[str, Any]:
    """The plain-JSON fields of the zip's ``data`` entry (``{}`` if it is absent or not JSON).

    Values that SB3 pickled (objects holding a ``:serialized:`` key) are dropped unread: this
    function never unpickles.
    """
    p = Path(path)
    with _open_zip(p) as archive:
        if DATA_ENTRY not in archive.namelist():
            return {}
        try:
            doc = json.loads(_entry_bytes(archive, DATA_ENTRY, p, MAX_DATA_BYTES).decode("utf-8"))
        except (ValueError, RecursionError):  # damaged, too large, not UTF-8, not JSON, or
            return {}  # nested too deeply for the parser
    if not isinstance(doc, dict):
        return {}
    return {k: v for k, v in doc.items() if not (isinstance(v, dict) and SERIALIZED_KEY in v)}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}"


def _hidden_layers(config: Any) -> list[list[int]]:
    """The hidden layer sizes the network of ``config`` is built with (``policy_kwargs``'s
    ``net_arch`` over ``config.net_arch``), one list per MLP; ``[]`` when not plain lists."""
    pk = config.algo_kwargs.get("policy_kwargs") if isinstance(config.algo_kwargs, dict) else None
    arch = pk.get("net_arch", config.net_arch) if isinstance(pk, dict) else config.net_arch
    archs = list(arch.values()) if isinstance(arch, dict) else [arch]
    out = []
    for a in archs:
        if not isinstance(a, list) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in a
        ):
            return []
        out.append(a)
    return out


def check_size(config: Any, state: Mapping[str, torch.Tensor], path: Path) -> None:
    """``ValueError`` naming ``path`` when the network of ``config`` needs more weights than
    ``state`` holds: its hidden layers alone (biases and the weights between consecutive
    layers) are a lower bound of the count, so the network need not be built (a config such as
    ``net_arch = [10**9]`` would otherwise try to allocate it) to see the file cannot fit."""
    have = sum(int(v.numel()) for v in state.values())
    layers = _hidden_layers(config)
    need = sum(sum(a) + sum(x * y for x, y in itertools.pairwise(a)) for a in layers)
    if need > have:
        raise ValueError(
            f"{path}: the policy weights do not fit the network rebuilt from its config "
            f"(its hidden layers need at least {need} weights, the file holds {have}): "
            "another net_arch?"
        )


def check_state(model: BaseAlgorithm, state: Mapping[str, torch.Tensor], path: Path) -> None:
    """``ValueError`` naming ``path`` unless ``state`` has exactly ``model.policy``'s keys and
    shapes and finite floating-point values."""
    expected = model.policy.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing {missing[:5]}" + (" ..." if len(missing) > 5 else ""))
        if unexpected:
            parts.append(f"unexpected {unexpected[:5]}" + (" ..." if len(unexpected) > 5 else ""))
        raise ValueError(
            f"{path}: the policy weights do not fit the network rebuilt from its config "
            f"({'; '.join(parts)}): another algorithm or architecture?"
        )
    shapes = [
        f"{k}: file {tuple(state[k].shape)} vs config {tuple(v.shape)}"
        for k, v in expected.items()
        if tuple(state[k].shape) != tuple(v.shape)
    ]
    if shapes:
        raise ValueError(
            f"{path}: the policy weights do not fit the network rebuilt from its config "
            f"({'; '.join(shapes[:5])}): another observation space or net_arch?"
        )
    kinds = [
        f"{k}: file {state[k].dtype}/{state[k].layout} vs config {v.dtype}/{v.layout}"
        for k, v in expected.items()
        if state[k].dtype != v.dtype or state[k].layout != v.layout
    ]
    if kinds:
        raise ValueError(
            f"{path}: the policy weights do not fit the network rebuilt from its config "
            f"(dtype or layout: {'; '.join(kinds[:5])})"
        )
    nonfinite = [
        k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())
    ]
    if nonfinite:
        raise ValueError(f"{path}: non-finite policy weights in {nonfinite[:5]}")


def safe_load(path: str | Path, config: Any) -> BaseAlgorithm:
    """The model of ``config`` (a :class:`~agents.train.TrainConfig`) with the weights of the
    SB3 zip ``path``; nothing in the file is unpickled (see the module docstring).

    The model is built on a one-env ``DummyVecEnv`` of ``config.make_single_env()``, on the CPU.

    Raises:
        ValueError: naming ``path`` (see :func:`read_policy_state`, :func:`check_state`) or the
            config's bad field.
    """
    from agents.train import build_model  # agents.train imports this module lazily

    p = Path(path)
    config.validate()
    state = read_policy_state(p)  # before building: a bad file fails fast
    check_size(config, state, p)  # before building: a huge net_arch is never allocated
    try:
        env = DummyVecEnv([config.make_single_env])
    except (ValueError, TypeError, KeyError, AssertionError) as exc:
        raise ValueError(
            f"{p}: cannot make the env of its train config ({_first_line(exc)})"
        ) from exc
    try:
        model = build_model(config, env)
    except (ValueError, TypeError, KeyError, AssertionError) as exc:
        env.close()
        raise ValueError(
            f"{p}: cannot rebuild the network from its train config ({_first_line(exc)})"
        ) from exc
    except Exception:
        env.close()
        raise
    check_state(model, state, p)
    model.policy.load_state_dict(state, strict=True)
    model.policy.set_training_mode(False)
    steps = read_plain_data(p).get("num_timesteps")
    if isinstance(steps, int) and not isinstance(steps, bool) and steps >= 0:
        model.num_timesteps = steps
    return model


__all__ = [
    "DATA_ENTRY",
    "MAX_DATA_BYTES",
    "MAX_ENTRY_BYTES",
    "POLICY_ENTRY",
    "check_size",
    "check_state",
    "read_plain_data",
    "read_policy_state",
    "safe_load",
]
