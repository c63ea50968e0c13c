"""Run records that prove themselves: what a record carries about itself, and the check on load.

Every record the harness writes (:meth:`grr_env.study.store.RunStore.save` via
:func:`grr_env.study.runner.run_study`) is stamped (:func:`stamp`) with

==================== ====== ===========================================================
key                  shape  meaning
==================== ====== ===========================================================
``schema_version``   ()     :data:`SCHEMA_VERSION` of the record layout
``key_config_hash``  ()     the configuration hash (the ``runs/<hash>/`` folder)
``key_filter``       ()     filter name
``key_resampler``    ()     resampler name
``key_params``       ()     the resampler's parameter tag of the file name (``default`` or a hash)
``key_run_index``    ()     run index
``n_steps``          ()     ``T``, the first-axis length of every per-step array
``n_particles``      ()     ``N`` (``ancestors`` is ``(T, N)``)
``n_landmarks``      ()     ``F`` (``final_feature_errors`` is ``(F,)``)
==================== ====== ===========================================================

:func:`check` tells why a record read from disk must not be used (``None``: it is sound):
a key or length field missing, a key that is not the one its file name and the configuration
give, an array whose length disagrees with the record's lengths, or a non-finite value where
none is allowed. The per-step check is generic: **every array with at least one axis is per-step**
(first axis ``T``) unless its name starts with one of :data:`NON_STEP_PREFIXES`, so per-step
arrays added to records later are covered without touching this module. Finite values are
required in the key and length fields, in the scalars of :data:`FINITE_SCALARS`, in ``times``,
and in ``pose_mean`` / ``pose_error`` before the step the filter diverged at (all steps when it
did not); elsewhere NaN has its documented meaning (e.g. "no landmark seen yet"). Every array
the summary reads must be there with its dtype kind and shape (:data:`LAYOUT`; a record without
one would count as a run without that value), ancestor indices must lie in ``[0, N)``, the
counts ``n_seen`` / ``distinct`` in ``[0, F]`` / ``[0, N]``, and ``run_index`` must be the key's.
A record that cannot even be examined (e.g. text where numbers belong) is rejected as
malformed: :func:`check` never raises.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Layout version of the self-describing record (bumped when the fields above change).
SCHEMA_VERSION: int = 1

#: Name prefixes of arrays that are not per-step (per landmark, per particle of one frame, ...).
NON_STEP_PREFIXES: tuple[str, ...] = ("final_", "frame_")

#: Fields :func:`stamp` adds (all 0-d).
KEY_FIELDS: tuple[str, ...] = (
    "schema_version",
    "key_config_hash",
    "key_filter",
    "key_resampler",
    "key_params",
    "key_run_index",
)
LENGTH_FIELDS: tuple[str, ...] = ("n_steps", "n_particles", "n_landmarks")

#: Scalars that must be finite in every record.
FINITE_SCALARS: tuple[str, ...] = ("diverged_at", "run_index", "run_time")

#: Per-step arrays every record has.
REQUIRED_STEP_ARRAYS: tuple[str, ...] = ("times", "pose_mean", "pose_error", "ancestors")

#: The layout of the arrays :func:`grr_env.study.runner.replay` writes: name -> (dtype kinds
#: (:attr:`numpy.dtype.kind`), shape; ``"T"``, ``"N"``, ``"F"``: the record's ``n_steps``,
#: ``n_particles``, ``n_landmarks``). Those of :data:`LAYOUT` are in every record (the summary
#: reads each of them: a record without one would silently count as a run without that value);
#: those of :data:`OPTIONAL_LAYOUT` (unknown data association) are checked when present.
_F, _I, _B = "f", "iu", "b"
LAYOUT: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "times": (_F, ("T",)),
    "pose_mean": (_F, ("T", 3)),
    "pose_cov": (_F, ("T", 3, 3)),
    "pose_error": (_F, ("T",)),
    "heading_error": (_F, ("T",)),
    "nees": (_F, ("T",)),
    "feature_rms": (_F, ("T",)),
    "n_seen": (_I, ("T",)),
    "ess": (_F, ("T",)),
    "resampled": (_B, ("T",)),
    "distinct": (_I, ("T",)),
    "ancestors": (_I, ("T", "N")),
    "eep": (_F, ("T",)),
    "dist_all": (_F, ("T",)),
    "grr_selected": (_F, ("T",)),
    "grr_dist_selected": (_F, ("T",)),
    "weights_reset": (_B, ("T",)),
    "step_time": (_F, ("T",)),
    # grr_env.study.diagnostics.DIAGNOSTIC_KEYS
    "rejection_ratio": (_F, ("T",)),
    "weight_cv": (_F, ("T",)),
    "groups_all_above_mean": (_F, ("T",)),
    "groups_even": (_F, ("T",)),
    "groups_qualifying": (_F, ("T",)),
    "weight_position_corr": (_F, ("T",)),
    "final_feature_errors": (_F, ("F",)),
    "diverged_at": (_I, ()),
    "run_index": (_I, ()),
    "run_time": (_F, ()),
    "n_particles": (_I, ()),
}
OPTIONAL_LAYOUT: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "assoc_accuracy": (_F, ("T",)),
    "map_size": (_I, ("T",)),
    "map_spurious": (_I, ("T",)),
    "map_missed": (_I, ("T",)),
    "assoc_accuracy_total": (_F, ()),
    "assoc_weighted_accuracy": (_F, ()),
    "clutter_association_rate": (_F, ()),
}
_KIND_NAMES = {_F: "float", _I: "integer", _B: "bool"}


@dataclass(frozen=True)
class RecordKey:
    """Who a record is: the run it belongs to (what its file name and folder encode)."""

    config_hash: str
    filter: str
    resampler: str
    params: str
    run_index: int

    def fields(self) -> dict[str, NDArray[Any]]:
        """The key fields as 0-d arrays."""
        return {
            "schema_version": np.asarray(SCHEMA_VERSION),
            "key_config_hash": np.asarray(self.config_hash),
            "key_filter": np.asarray(self.filter),
            "key_resampler": np.asarray(self.resampler),
            "key_params": np.asarray(self.params),
            "key_run_index": np.asarray(int(self.run_index)),
        }


def is_step_array(name: str, value: NDArray[Any]) -> bool:
    """Whether ``name`` is a per-step array (first axis = the step count; module docstring)."""
    return np.ndim(value) >= 1 and not name.startswith(NON_STEP_PREFIXES)


def stamp(record: Mapping[str, Any], key: RecordKey) -> dict[str, NDArray[Any]]:
    """``record`` with its key and lengths added (``ValueError`` if it is not self-consistent:
    a record that fails :func:`check` right after it was computed is a bug, never written)."""
    rec = {k: np.asarray(v) for k, v in record.items()}
    times = rec.get("times")
    if times is None or times.ndim != 1:
        raise ValueError("a run record needs a 1-d 'times' array (one entry per step)")
    anc = rec.get("ancestors")
    n = int(anc.shape[1]) if anc is not None and anc.ndim == 2 else int(rec["n_particles"])
    ffe = rec.get("final_feature_errors")
    rec.update(key.fields())
    rec["n_steps"] = np.asarray(len(times))
    rec["n_particles"] = np.asarray(n)
    rec["n_landmarks"] = np.asarray(-1 if ffe is None else len(ffe))
    reason = check(rec, key, n_particles=n)
    if reason is not None:
        raise ValueError(f"run record {key.filter}/{key.resampler}/r{key.run_index}: {reason}")
    return rec


def _scalar(rec: Mapping[str, NDArray[Any]], name: str) -> Any:
    v = rec[name]
    if v.ndim != 0:
        raise _Bad(f"{name} is not a scalar (shape {v.shape})")
    return v.item()


class _Bad(Exception):
    pass


def check(
    rec: Mapping[str, NDArray[Any]], expected: RecordKey, n_particles: int | None = None
) -> str | None:
    """Why ``rec`` must not be used as run ``expected`` (``None``: it is sound).

    Args:
        rec: the arrays read from the record file.
        expected: the key its file name and configuration give.
        n_particles: the configuration's particle count (``None``: not checked).
    """
    try:
        _check(rec, expected, n_particles)
    except _Bad as exc:
        return str(exc)
    except Exception as exc:  # a malformed record must be rejected, never crash the study
        return f"malformed ({type(exc).__name__}: {exc})"
    return None


def _check(rec: Mapping[str, NDArray[Any]], expected: RecordKey, n_particles: int | None) -> None:
    missing = [k for k in (*KEY_FIELDS, *LENGTH_FIELDS, *FINITE_SCALARS) if k not in rec]
    missing += [k for k in REQUIRED_STEP_ARRAYS if k not in rec]
    missing += [k for k in LAYOUT if k not in rec and k not in missing]
    if missing:
        raise _Bad(f"missing {', '.join(missing)}")
    for name in (*KEY_FIELDS, *LENGTH_FIELDS, *FINITE_SCALARS):
        v = _scalar(rec, name)
        if isinstance(v, float) and not np.isfinite(v):
            raise _Bad(f"{name} is {v}")
    version = _scalar(rec, "schema_version")
    if version != SCHEMA_VERSION:
        raise _Bad(f"schema version {version}, expected {SCHEMA_VERSION}")
    want = {
        "key_config_hash": expected.config_hash,
        "key_filter": expected.filter,
        "key_resampler": expected.resampler,
        "key_params": expected.params,
        "key_run_index": int(expected.run_index),
    }
    for name, value in want.items():
        got = _scalar(rec, name)
        if got != value:
            raise _Bad(f"{name} is {got!r}, the file name and configuration give {value!r}")
    t, n, f = (int(_scalar(rec, k)) for k in LENGTH_FIELDS)
    if t < 1:
        raise _Bad(f"n_steps is {t}")
    if n_particles is not None and n != n_particles:
        raise _Bad(f"n_particles is {n}, the configuration has {n_particles}")
    for name, v in rec.items():
        if is_step_array(name, v) and v.shape[0] != t:
            raise _Bad(f"{name} has {v.shape[0]} steps, the record {t}")
    if rec["ancestors"].shape != (t, n):
        raise _Bad(f"ancestors has shape {rec['ancestors'].shape}, expected ({t}, {n})")
    ffe = rec.get("final_feature_errors")
    if ffe is not None and ffe.shape != (f,):
        raise _Bad(f"final_feature_errors has shape {ffe.shape}, expected ({f},)")
    sizes = {"T": t, "N": n, "F": f}
    for name, (kinds, dims) in (*LAYOUT.items(), *OPTIONAL_LAYOUT.items()):
        v = rec.get(name)
        if v is None:
            continue
        if v.dtype.kind not in kinds:
            raise _Bad(f"{name} has dtype {v.dtype}, expected {_KIND_NAMES[kinds]}")
        shape = tuple(sizes[d] if isinstance(d, str) else d for d in dims)
        if v.shape != shape:
            raise _Bad(f"{name} has shape {v.shape}, expected {shape}")
    if _scalar(rec, "run_index") != _scalar(rec, "key_run_index"):
        raise _Bad(
            f"run_index is {_scalar(rec, 'run_index')}, its key {_scalar(rec, 'key_run_index')}"
        )
    anc = rec["ancestors"]
    if anc.size and (int(anc.min()) < 0 or int(anc.max()) >= n):
        raise _Bad(f"ancestors holds indices outside [0, {n})")
    for name, hi in (("n_seen", f), ("distinct", n)):
        v = rec[name]
        if v.size and (int(v.min()) < 0 or int(v.max()) > hi):
            raise _Bad(f"{name} holds values outside [0, {hi}]")
    if not np.isfinite(rec["times"]).all():
        raise _Bad("times holds non-finite values")
    diverged = int(_scalar(rec, "diverged_at"))
    if not -1 <= diverged < t:
        raise _Bad(f"diverged_at is {diverged}, outside [-1, {t})")
    upto = t if diverged < 0 else diverged
    for name in ("pose_mean", "pose_error"):
        bad = ~np.isfinite(rec[name][:upto])
        if bad.any():
            step = int(np.argwhere(bad)[0][0])
            raise _Bad(f"{name} is non-finite at step {step} (the filter did not diverge there)")
