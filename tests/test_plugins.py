"""Plugins: resamplers and filters registered in code and through entry points of an installed
distribution (a tiny one this test writes to a temporary directory and puts on ``sys.path``)."""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import filters
from filters import registry
from filters.registry import get_resampler, resample
from filters.resampling import Resampler

# the test distribution also declares a clashing "rsr"; only the test about it checks the warning
pytestmark = pytest.mark.filterwarnings("ignore::filters.registry.PluginWarning")

PLUGIN_MODULE = "grr_slam_test_plugin"

_MODULE_SOURCE = '''
"""A third-party plugin for grr-slam (written by tests/test_plugins.py)."""
import numpy as np

from filters.resampling import ResampleResult, rsr


def reverse_rsr(weights, rng, poses=None, shift=0):
    """A resampling function: RSR's indices, rotated by ``shift``."""
    return np.roll(rsr(weights, rng), shift)


def bad_indices(weights, rng, poses=None):
    return np.full(weights.shape[0] + 1, 0)


class KeepAll:
    """A resampler class: every particle once (``name``, ``needs_poses``, ``resample``)."""

    name = "keepall"
    needs_poses = False

    def __init__(self, offset=0):
        self.offset = offset

    def resample(self, weights, rng, poses=None):
        n = weights.shape[0]
        return ResampleResult((np.arange(n) + self.offset) % n)


class EchoFilter:
    """A filter factory: remembers its parameters."""

    def __init__(self, **params):
        self.params = params
'''

_ENTRY_POINTS = f"""
[grr_slam.resamplers]
myplugin = {PLUGIN_MODULE}:reverse_rsr
keepall = {PLUGIN_MODULE}:KeepAll
badindices = {PLUGIN_MODULE}:bad_indices
broken = {PLUGIN_MODULE}_missing:nothing
rsr = {PLUGIN_MODULE}:reverse_rsr

[grr_slam.filters]
echofilter = {PLUGIN_MODULE}:EchoFilter
"""


@pytest.fixture
def plugin_dist(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """Install the plugin distribution into ``tmp_path`` (module + ``*.dist-info``)."""
    (tmp_path / f"{PLUGIN_MODULE}.py").write_text(_MODULE_SOURCE)
    info = tmp_path / "grr_slam_test_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: grr-slam-test-plugin\nVersion: 0.1\n"
    )
    (info / "entry_points.txt").write_text(textwrap.dedent(_ENTRY_POINTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.clear_plugin_cache()
    try:
        yield tmp_path
    finally:
        registry.clear_plugin_cache()
        sys.modules.pop(PLUGIN_MODULE, None)


W = np.array([0.1, 0.2, 0.3, 0.4])


def test_entry_point_resampler_function(plugin_dist: Path) -> None:
    assert "myplugin" in registry.available_resamplers()
    assert PLUGIN_MODULE not in sys.modules  # listed without importing it
    idx = filters.resample("myplugin", W, np.random.default_rng(0))
    assert PLUGIN_MODULE in sys.modules
    expected = np.roll(filters.resample("rsr", W, np.random.default_rng(0)), 0)
    np.testing.assert_array_equal(idx, expected)
    shifted = resample("myplugin", W, np.random.default_rng(0), shift=1)
    np.testing.assert_array_equal(shifted, np.roll(expected, 1))
    scheme = get_resampler("myplugin")
    assert isinstance(scheme, Resampler) and scheme.name == "myplugin"
    with pytest.raises(ValueError, match="bad parameters"):
        get_resampler("myplugin", nope=1)


def test_entry_point_resampler_class(plugin_dist: Path) -> None:
    idx = filters.resample("keepall", W, np.random.default_rng(0), offset=1)
    np.testing.assert_array_equal(idx, [1, 2, 3, 0])
    with pytest.raises(ValueError, match="accepted: offset"):
        get_resampler("keepall", shift=1)


def test_entry_point_filter(plugin_dist: Path) -> None:
    assert "echofilter" in filters.available_filters()
    assert {"fastslam1", "fastslam2"} <= set(filters.available_filters())
    factory = registry.get_filter_factory("echofilter")
    assert factory(n_particles=3).params == {"n_particles": 3}


def test_plugin_cannot_replace_a_builtin(plugin_dist: Path) -> None:
    with pytest.warns(registry.PluginWarning, match="'rsr'.*skipped"):
        registry.available_resamplers()
    assert type(get_resampler("rsr")).__name__ == "RsrResampler"


def test_broken_plugin_is_an_import_error_and_harms_nothing_else(plugin_dist: Path) -> None:
    with pytest.raises(ImportError, match=r"'broken'.*failed to load"):
        get_resampler("broken")
    assert filters.resample("systematic", W, np.random.default_rng(0)).shape == (4,)


def test_plugin_returning_bad_indices_is_caught(plugin_dist: Path) -> None:
    with pytest.raises(ValueError, match="'badindices' returned shape"):
        filters.resample("badindices", W, np.random.default_rng(0))


def test_plugins_are_gone_after_cleanup() -> None:
    """Runs without the fixture: nothing of the plugin distribution is left."""
    assert "myplugin" not in registry.available_resamplers()
    assert "echofilter" not in registry.available_filters()
    with pytest.raises(ValueError, match="unknown resampler 'myplugin'"):
        get_resampler("myplugin")


# ---------------------------------------------------------------------------------------------
# registration in code


@pytest.fixture
def scratch_names() -> Iterator[list[str]]:
    names: list[str] = []
    try:
        yield names
    finally:
        for name in names:
            if name in registry._RESAMPLERS.entries:
                registry.unregister_resampler(name)
            if name in registry._FILTERS.entries:
                registry.unregister_filter(name)


def _first_particle(weights: np.ndarray, rng: np.random.Generator, poses: object = None) -> object:
    return np.zeros(weights.shape[0], dtype=int)


def test_register_a_plain_function(scratch_names: list[str]) -> None:
    scratch_names.append("first")
    filters.register_resampler("first", _first_particle)
    assert "first" in filters.available_resamplers()
    np.testing.assert_array_equal(filters.resample("first", W, np.random.default_rng(0)), 0)
    # the wrapper validates the inputs before calling the function
    with pytest.raises(ValueError, match="sum to 1"):
        filters.resample("first", np.ones(4), np.random.default_rng(0))


def test_register_a_function_that_needs_poses(scratch_names: list[str]) -> None:
    scratch_names.append("nearest")

    def nearest(weights: np.ndarray, rng: np.random.Generator, poses: np.ndarray) -> object:
        return np.full(weights.shape[0], int(np.argmin(np.hypot(poses[:, 0], poses[:, 1]))))

    filters.register_resampler("nearest", nearest, needs_poses=True)
    poses = np.array([[3.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [5.0, 0, 0]])
    assert get_resampler("nearest").needs_poses
    np.testing.assert_array_equal(
        filters.resample("nearest", W, np.random.default_rng(0), poses), 1
    )
    with pytest.raises(ValueError, match="needs the particle poses"):
        filters.resample("nearest", W, np.random.default_rng(0))


def test_register_an_instance_and_a_class(scratch_names: list[str]) -> None:
    scratch_names.extend(["inst", "cls"])
    filters.register_resampler("inst", get_resampler("systematic"))
    assert get_resampler("inst").name == "systematic"
    with pytest.raises(ValueError, match="takes no parameters"):
        get_resampler("inst", x=1)
    filters.register_resampler("cls", type(get_resampler("residual")))
    assert get_resampler("cls").resample(W, np.random.default_rng(0)).indices.shape == (4,)


def test_builtins_are_not_silently_overwritten(scratch_names: list[str]) -> None:
    with pytest.raises(ValueError, match=r"'rsr' is a built-in resampler name.*overwrite=True"):
        filters.register_resampler("rsr", _first_particle)
    scratch_names.append("rsr")
    filters.register_resampler("rsr", _first_particle, overwrite=True)
    np.testing.assert_array_equal(filters.resample("rsr", W, np.random.default_rng(0)), 0)
    registry.unregister_resampler("rsr")  # the built-in comes back
    assert type(get_resampler("rsr")).__name__ == "RsrResampler"


def test_registered_names_are_not_silently_overwritten(scratch_names: list[str]) -> None:
    scratch_names.append("dup")
    filters.register_resampler("dup", _first_particle)
    filters.register_resampler("dup", _first_particle)  # the same definition again: fine

    def other(weights: np.ndarray, rng: np.random.Generator, poses: object = None) -> object:
        return np.zeros(weights.shape[0], dtype=int)

    with pytest.raises(ValueError, match="already a registered"):
        filters.register_resampler("dup", other)


def test_register_filter(scratch_names: list[str]) -> None:
    scratch_names.append("myslam")

    class MySlam:
        def __init__(self, **params: object) -> None:
            self.params = params

    filters.register_filter("myslam", MySlam)
    assert "myslam" in filters.available_filters()
    assert registry.get_filter_factory("myslam") is MySlam
    with pytest.raises(ValueError, match="'fastslam2' is already a registered filter name"):
        filters.register_filter("fastslam2", MySlam)
    with pytest.raises(ValueError, match=r"unknown filter 'nope'.*fastslam2"):
        registry.get_filter_factory("nope")


@pytest.mark.parametrize(
    ("name", "factory", "exc", "match"),
    [
        ("", _first_particle, ValueError, "non-empty"),
        ("a b", _first_particle, ValueError, "whitespace"),
        (3, _first_particle, TypeError, "str"),
        ("ok", 42, TypeError, "must be a class"),
    ],
)
def test_bad_registrations(name: object, factory: object, exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        filters.register_resampler(name, factory)  # type: ignore[arg-type]


def test_factory_returning_a_non_resampler_is_a_type_error(scratch_names: list[str]) -> None:
    scratch_names.append("junk")
    filters.register_resampler("junk", lambda: object(), kind="factory")
    with pytest.raises(TypeError, match="lacks the Resampler interface"):
        get_resampler("junk")
