"""Imports inside ``filters/`` go one way (issue 15): the lower modules — kernels, weights,
resampling schemes, KD grouping, GRR, motion, landmarks, belief, validation — import nothing
above them, and no two modules import each other (function-level imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

import filters

PKG = Path(filters.__file__).parent
LOWER = {
    "angles", "batch_kernels", "belief", "grr", "kdtree", "kernels", "kernels_ml", "landmark_store",
    "landmarks", "motion",
    "resampling", "validation", "weights",
}  # fmt: skip
UPPER = {"__init__", "association", "batch", "fastslam", "registry"}


def _imports(path: Path) -> set[str]:
    """``filters`` modules imported anywhere in ``path`` (module level or inside functions)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            parts = node.module.split(".")
            if parts[0] != "filters":
                continue
            if len(parts) > 1:
                out.add(parts[1])
            else:  # from filters import x, y: submodules, or the package's own names
                for a in node.names:
                    out.add(a.name if (PKG / f"{a.name}.py").exists() else "__init__")
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "filters":
                    out.add(parts[1] if len(parts) > 1 else "__init__")
    out.discard(path.stem)
    return out


def _graph() -> dict[str, set[str]]:
    return {p.stem: _imports(p) for p in sorted(PKG.glob("*.py"))}


def test_every_module_is_classified() -> None:
    assert set(_graph()) == LOWER | UPPER


def test_lower_modules_import_nothing_above_them() -> None:
    for mod, deps in _graph().items():
        if mod in LOWER:
            assert not deps & UPPER, f"filters.{mod} imports {sorted(deps & UPPER)}"


def test_the_import_graph_has_no_cycle() -> None:
    graph = _graph()
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            assert state.get(d) != 1, f"import cycle: {' -> '.join([*path, m, d])}"
            if d not in state:
                visit(d, [*path, m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])


def test_ml_association_is_dispatched_without_a_back_import() -> None:
    from filters.association import FastSLAM2ML
    from filters.fastslam import FastSLAM2

    assert type(FastSLAM2(association="ml", n_particles=4, seed=0)) is FastSLAM2ML
