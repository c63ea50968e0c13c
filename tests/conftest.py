"""Fixtures shared by the study harness's tests (``test_study``, ``test_study_integrity``,
``test_audit_study``): the small room world, the CLI with only ``compare`` registered, and a
finished 4-run study to damage copies of."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import grr_env.cli
from grr_env.study import run_study

#: ``grr_env.cli.main``'s signature: arguments in, exit status out.
Cli = Callable[[list[str]], int]


@pytest.fixture(scope="module")
def world_path(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The room world of ``tests.test_study._room`` as a JSON file."""
    from tests.test_study import _room

    path = tmp_path_factory.mktemp("world") / "room.json"
    path.write_text(json.dumps(_room()))
    return str(path)


@pytest.fixture
def cli(monkeypatch: pytest.MonkeyPatch) -> Iterator[Cli]:
    """``grr_env.cli.main`` with only the compare sub-command registered (isolated from the
    other sub-commands' modules)."""
    monkeypatch.setattr(grr_env.cli, "BUILTIN_COMMANDS", ("grr_env.study.cli",))
    yield grr_env.cli.main


@pytest.fixture(scope="module")
def clean_study(world_path: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 4-run study (RSR and GRR, ``tests.test_study._config``) to damage copies of."""
    from tests.test_study import _config

    out = tmp_path_factory.mktemp("clean")
    run_study(_config(world_path), out, workers=1, progress=False)
    return out
