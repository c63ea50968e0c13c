"""Name registry of resamplers and filters, with plugins from package entry points.

Two tables map names to factories:

* **resamplers** — ``factory(**params) -> Resampler`` (:class:`filters.resampling.Resampler`).
  Built in: ``rsr``, ``grr``, ``systematic``, ``stratified``, ``multinomial``, ``residual``.
* **filters** — ``factory(**params) -> filter``; the FastSLAM classes register themselves from
  :mod:`filters.fastslam` (``fastslam1``, ``fastslam2``).

Registering in code::

    from filters.registry import register_resampler, register_filter
    register_resampler("mine", MyResampler)          # a class/factory taking keyword params
    register_resampler("fn", my_fn)                  # or f(weights, rng, poses=None) -> indices
    register_filter("myslam", MySlam)

What may be registered as a resampler (``kind="auto"`` decides in this order):

1. a class — a factory: ``cls(**params)`` must give a :class:`Resampler`;
2. a :class:`Resampler` instance — used as is (it takes no params);
3. a callable with at least two required positional parameters — a *resampling function*
   ``f(weights, rng, poses=None, **params) -> (N,) indices``; it is wrapped in a
   :class:`FunctionResampler` that validates the inputs and the returned indices. It needs
   poses if it has an attribute ``needs_poses = True`` (or ``needs_poses=True`` is passed);
4. any other callable — a factory.

``kind="factory"`` or ``kind="function"`` forces the reading.

Plugins: a distribution declares entry points in the groups ``grr_slam.resamplers`` and
``grr_slam.filters``; the entry-point name is the scheme/filter name and the object it points to
is registered as above. Entry points are scanned on the first lookup of a name that is not
registered (and by ``available_*``), and an entry point is imported only when its name is
requested. A plugin never replaces a name registered in code or built in (it is skipped with a
:class:`PluginWarning`); an entry point that fails to import raises ``ImportError`` naming it.
:func:`clear_plugin_cache` forgets the scan and the plugin registrations (tests, or after
installing a plugin into a running interpreter).

Names: non-empty strings without whitespace. Registering an existing name raises
``ValueError`` unless ``overwrite=True`` — so built-in names are never replaced silently; a
factory with the same module and qualified name as the registered one (the same definition,
re-imported) replaces it without complaint.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import inspect
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeGuard

import numpy as np
from numpy.typing import ArrayLike

from filters.grr import GrrResampler
from filters.resampling import (
    FloatArray,
    IntArray,
    MultinomialResampler,
    Resampler,
    ResampleResult,
    ResamplerFactory,
    ResidualResampler,
    RsrResampler,
    StratifiedResampler,
    SystematicResampler,
    check_indices,
    check_poses,
    check_rng,
    check_weights,
)

RESAMPLER_GROUP = "grr_slam.resamplers"
FILTER_GROUP = "grr_slam.filters"

FilterFactory = Callable[..., Any]
ResamplerKind = Literal["auto", "factory", "function"]


class PluginWarning(UserWarning):
    """A plugin entry point was skipped (name clash or duplicate)."""


BUILTIN_RESAMPLERS: dict[str, ResamplerFactory] = {
    "rsr": RsrResampler,
    "grr": GrrResampler,
    "systematic": SystematicResampler,
    "stratified": StratifiedResampler,
    "multinomial": MultinomialResampler,
    "residual": ResidualResampler,
}


@dataclass
class _Table:
    """One name table: entries registered in code or built in, plus plugin entries."""

    kind: str
    group: str
    entries: dict[str, Callable[..., Any]] = field(default_factory=dict)
    builtin: frozenset[str] = frozenset()
    plugin_names: set[str] = field(default_factory=set)
    entry_points: dict[str, importlib.metadata.EntryPoint] | None = None

    def scan(self) -> dict[str, importlib.metadata.EntryPoint]:
        if self.entry_points is None:
            found: dict[str, importlib.metadata.EntryPoint] = {}
            for ep in importlib.metadata.entry_points(group=self.group):
                if ep.name in found:
                    if found[ep.name].value != ep.value:
                        warnings.warn(
                            f"{self.kind} plugin {ep.name!r}: entry point {ep.value!r} ignored, "
                            f"{found[ep.name].value!r} came first",
                            PluginWarning,
                            stacklevel=3,
                        )
                    continue
                if not _valid_name(ep.name) or ep.name in self.entries:
                    why = "is not a valid name" if not _valid_name(ep.name) else "is taken"
                    warnings.warn(
                        f"{self.kind} plugin {ep.name!r} ({ep.value!r}) skipped: the name {why}",
                        PluginWarning,
                        stacklevel=3,
                    )
                    continue
                found[ep.name] = ep
            self.entry_points = found
        return self.entry_points

    def names(self) -> tuple[str, ...]:
        return tuple(sorted(set(self.entries) | set(self.scan())))


_RESAMPLERS = _Table(
    "resampler", RESAMPLER_GROUP, dict(BUILTIN_RESAMPLERS), frozenset(BUILTIN_RESAMPLERS)
)
_FILTERS = _Table("filter", FILTER_GROUP)


def _valid_name(name: object) -> bool:
    return isinstance(name, str) and bool(name) and not any(c.isspace() for c in name)


def _check_name(name: object, kind: str) -> str:
    if not isinstance(name, str):
        raise TypeError(f"{kind} name must be a str, got {type(name).__name__} {name!r}")
    if not _valid_name(name):
        raise ValueError(f"{kind} name must be non-empty without whitespace, got {name!r}")
    return name


def _same_definition(a: object, b: object) -> bool:
    key_a = (getattr(a, "__module__", None), getattr(a, "__qualname__", None))
    key_b = (getattr(b, "__module__", None), getattr(b, "__qualname__", None))
    return a is b or (key_a[1] is not None and key_a == key_b)


def _add(
    table: _Table,
    name: str,
    entry: Callable[..., Any],
    original: object,
    overwrite: bool,
    *,
    plugin: bool = False,
) -> None:
    current = table.entries.get(name)
    if current is not None and not overwrite:
        same = _same_definition(getattr(current, "__wrapped_original__", current), original)
        if not same:
            where = "a built-in" if name in table.builtin else "already a registered"
            raise ValueError(
                f"{name!r} is {where} {table.kind} name; pass overwrite=True to replace it "
                f"(registered: {', '.join(table.names())})"
            )
    table.entries[name] = entry
    if plugin:
        table.plugin_names.add(name)
    else:
        table.plugin_names.discard(name)


# ---------------------------------------------------------------------------------------------
# Resamplers


@dataclass(frozen=True)
class FunctionResampler:
    """A resampling function ``f(weights, rng, poses=None, **params) -> indices`` as a
    :class:`Resampler`: inputs validated before the call, indices ``(N,)`` in ``[0, N)`` after.
    """

    name: str
    func: Callable[..., ArrayLike]
    needs_poses: bool = False
    params: Mapping[str, Any] = field(default_factory=dict)

    def resample(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """Call the function on validated inputs; check its output."""
        w = check_weights(weights)
        check_rng(rng)
        n = w.shape[0]
        p = check_poses(poses, n) if self.needs_poses else poses
        out = self.func(w, rng, p, **self.params)
        return ResampleResult(check_indices(out, n, self.name))


def _looks_like_resampler(obj: object) -> TypeGuard[Resampler]:
    """Has the :class:`Resampler` interface: a ``resample`` method, ``name``, ``needs_poses``."""
    return (
        not inspect.isclass(obj)
        and callable(getattr(obj, "resample", None))
        and isinstance(getattr(obj, "name", None), str)
        and hasattr(obj, "needs_poses")
    )


def _is_resample_function(obj: Callable[..., Any]) -> bool:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    positional = [
        p
        for p in sig.parameters.values()
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty
    ]
    return len(positional) >= 2


def _function_factory(
    name: str, func: Callable[..., ArrayLike], needs_poses: bool
) -> ResamplerFactory:
    def factory(**params: Any) -> Resampler:
        try:
            inspect.signature(func).bind(None, None, None, **params)
        except TypeError as exc:
            raise ValueError(
                f"resampler {name!r}: bad parameters {sorted(params)}: {exc}"
            ) from None
        return FunctionResampler(name, func, needs_poses, dict(params))

    factory.__wrapped_original__ = func  # type: ignore[attr-defined]
    return factory


def _instance_factory(name: str, instance: Resampler) -> ResamplerFactory:
    def factory(**params: Any) -> Resampler:
        if params:
            raise ValueError(
                f"resampler {name!r} is a fixed instance and takes no parameters, "
                f"got {sorted(params)}"
            )
        return instance

    factory.__wrapped_original__ = instance  # type: ignore[attr-defined]
    return factory


def _as_resampler_factory(
    name: str, obj: object, kind: ResamplerKind, needs_poses: bool | None
) -> ResamplerFactory:
    if kind not in ("auto", "factory", "function"):
        raise ValueError(f"kind must be 'auto', 'factory' or 'function', got {kind!r}")
    if not callable(obj) and not _looks_like_resampler(obj):
        raise TypeError(
            f"resampler {name!r} must be a class, a factory, a Resampler instance or "
            f"a function, got {type(obj).__name__}"
        )
    if kind == "auto":
        if inspect.isclass(obj):
            kind = "factory"
        elif _looks_like_resampler(obj):
            return _instance_factory(name, obj)
        elif callable(obj) and _is_resample_function(obj):
            kind = "function"
        else:
            kind = "factory"
    if kind == "function":
        assert callable(obj)
        flag = bool(getattr(obj, "needs_poses", False)) if needs_poses is None else needs_poses
        return _function_factory(name, obj, flag)
    assert callable(obj)
    factory: ResamplerFactory = obj
    return factory


def register_resampler(
    name: str,
    factory: object,
    *,
    overwrite: bool = False,
    kind: ResamplerKind = "auto",
    needs_poses: bool | None = None,
) -> None:
    """Register a resampler under ``name`` (module docstring: what ``factory`` may be).

    Raises ``ValueError`` if ``name`` is taken (built in or registered) and ``overwrite`` is
    false; ``TypeError`` if ``factory`` is not callable.
    """
    name = _check_name(name, "resampler")
    entry = _as_resampler_factory(name, factory, kind, needs_poses)
    _add(_RESAMPLERS, name, entry, factory, overwrite)


def unregister_resampler(name: str) -> None:
    """Remove ``name`` (a replaced built-in gets its original back); unknown: ``ValueError``."""
    if name not in _RESAMPLERS.entries:
        raise ValueError(
            f"no resampler {name!r} registered; registered: "
            f"{', '.join(sorted(_RESAMPLERS.entries))}"
        )
    if name in BUILTIN_RESAMPLERS:
        _RESAMPLERS.entries[name] = BUILTIN_RESAMPLERS[name]
    else:
        del _RESAMPLERS.entries[name]
    _RESAMPLERS.plugin_names.discard(name)


def _lookup(table: _Table, name: object) -> Callable[..., Any]:
    key = _check_name(name, table.kind)
    entry = table.entries.get(key)
    if entry is not None:
        return entry
    ep = table.scan().get(key)
    if ep is None:
        raise ValueError(f"unknown {table.kind} {key!r}; valid: {', '.join(table.names())}")
    try:
        obj = ep.load()
    except Exception as exc:
        raise ImportError(
            f"{table.kind} plugin {key!r} (entry point {ep.value!r} in group {table.group!r}) "
            f"failed to load: {type(exc).__name__}: {exc}"
        ) from exc
    if table is _RESAMPLERS:
        loaded: Callable[..., Any] = _as_resampler_factory(key, obj, "auto", None)
    else:
        if not callable(obj):
            raise TypeError(f"filter plugin {key!r} ({ep.value!r}) is not callable")
        loaded = obj
    _add(table, key, loaded, obj, overwrite=False, plugin=True)
    return loaded


def _signature(factory: Callable[..., Any]) -> inspect.Signature | None:
    """``inspect.signature`` (slow: tens of microseconds) cached per factory."""
    try:
        return _cached_signature(factory)
    except TypeError:  # unhashable factory
        return _uncached_signature(factory)


def _uncached_signature(factory: Callable[..., Any]) -> inspect.Signature | None:
    try:
        return inspect.signature(factory)
    except (TypeError, ValueError):
        return None


_cached_signature = functools.lru_cache(maxsize=128)(_uncached_signature)


def get_resampler(name: str, **params: Any) -> Resampler:
    """Build the resampler registered as ``name`` with ``params``.

    Unknown names raise ``ValueError`` listing the valid ones; parameters the factory does not
    accept, or out of range, raise ``ValueError``; a factory that does not return a
    :class:`Resampler` raises ``TypeError``.
    """
    factory = _lookup(_RESAMPLERS, name)
    sig = _signature(factory) if params else None
    if sig is not None:
        try:
            sig.bind(**params)
        except TypeError:
            accepted = [
                p.name
                for p in sig.parameters.values()
                if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
            ]
            raise ValueError(
                f"resampler {name!r} got unexpected parameter(s) {sorted(params)}; "
                f"accepted: {', '.join(accepted) if accepted else 'none'}"
            ) from None
    resampler = factory(**params)
    if not _looks_like_resampler(resampler):
        raise TypeError(
            f"resampler {name!r}: its factory returned {type(resampler).__name__}, which lacks "
            "the Resampler interface (name, needs_poses, resample)"
        )
    # (a cheap structural check: isinstance against the runtime Protocol costs ~30 us)
    return resampler


def resample(
    name: str,
    weights: FloatArray,
    rng: np.random.Generator,
    poses: FloatArray | None = None,
    **params: Any,
) -> IntArray:
    """One-call form: ``(N,)`` ancestor indices from the scheme ``name`` built with ``params``."""
    return get_resampler(name, **params).resample(weights, rng, poses).indices


def available_resamplers() -> tuple[str, ...]:
    """Sorted names of all resamplers: built in, registered, and declared by plugins."""
    return _RESAMPLERS.names()


# ---------------------------------------------------------------------------------------------
# Filters


def register_filter(name: str, factory: FilterFactory, *, overwrite: bool = False) -> None:
    """Register a filter factory (``factory(**params) -> filter``) under ``name``.

    Raises ``ValueError`` if ``name`` is taken by another factory and ``overwrite`` is false.
    """
    name = _check_name(name, "filter")
    if not callable(factory):
        raise TypeError(f"filter {name!r}: factory must be callable, got {type(factory).__name__}")
    _add(_FILTERS, name, factory, factory, overwrite)


def unregister_filter(name: str) -> None:
    """Remove the filter ``name``; unknown names raise ``ValueError``."""
    if name not in _FILTERS.entries:
        raise ValueError(
            f"no filter {name!r} registered; registered: {', '.join(sorted(_FILTERS.entries))}"
        )
    del _FILTERS.entries[name]
    _FILTERS.plugin_names.discard(name)


def get_filter_factory(name: str) -> FilterFactory:
    """The factory registered (or declared by a plugin) as ``name``; unknown: ``ValueError``."""
    return _lookup(_FILTERS, name)


def available_filters() -> tuple[str, ...]:
    """Sorted names of all filters: registered in code and declared by plugins."""
    return _FILTERS.names()


# ---------------------------------------------------------------------------------------------


def clear_plugin_cache() -> None:
    """Forget scanned entry points and unregister everything loaded from plugins."""
    importlib.invalidate_caches()
    for table in (_RESAMPLERS, _FILTERS):
        for name in table.plugin_names:
            table.entries.pop(name, None)
        table.plugin_names.clear()
        table.entry_points = None
