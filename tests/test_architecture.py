"""The package's structure: imports point down (no cycle, imports inside functions included),
the schema imports no kernel, every estimator name is spelled in one source file, the kernel
cache key covers only the kernel modules, and every packed layout has one definition."""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

import pytest

from mecanum import _jit, layout
from mecanum.estimation import registry

SRC = Path(__file__).resolve().parents[1] / "src" / "mecanum"


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _resolve(module: str, path: Path, node: ast.ImportFrom | ast.Import) -> set[str]:
    """The mecanum modules an import statement in ``module`` (file ``path``) loads."""
    out: set[str] = set()
    if isinstance(node, ast.Import):
        for a in node.names:
            if a.name.startswith("mecanum"):
                out.add(a.name)
        return out
    if node.level:
        pkg = module.split(".")
        if path.name != "__init__.py":
            pkg = pkg[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join(pkg + ([node.module] if node.module else []))
    else:
        base = node.module or ""
    if not base.startswith("mecanum"):
        return out
    for a in node.names:
        sub = f"{base}.{a.name}"
        out.add(sub if sub in MODULES else base)
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the mecanum modules it imports anywhere (module level or in a function),
    without the implicit package ``__init__`` imports and the type-checking-only ones."""
    graph = {}
    for mod, path in MODULES.items():
        edges: set[str] = set()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        typing_only = {  # ``if TYPE_CHECKING:`` imports never run
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and ast.unparse(block.test).endswith("TYPE_CHECKING")
            for n in ast.walk(block)
        }
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in typing_only:
                edges |= _resolve(mod, path, node)
        edges.discard(mod)
        graph[mod] = {e for e in edges if e in MODULES}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def _closure(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for m in graph[todo.pop()]:
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


def test_the_import_graph_resolves_relative_imports() -> None:
    g = import_graph()
    assert "mecanum.estimation.ring" in g["mecanum.estimation.kalman"]
    assert "mecanum._checks" in g["mecanum.params"]
    assert "mecanum.layout" in g["mecanum.params"]


def test_no_import_cycle_among_modules() -> None:
    assert _cycle(import_graph()) is None


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_schema_imports_no_kernel_of_the_loop() -> None:
    reached = _closure(import_graph(), "mecanum.scenario")
    forbidden = {
        "mecanum.sim",
        "mecanum.control.controller",
        "mecanum.estimation.family",
        "mecanum.estimation.kalman",
        "mecanum.estimation.rectification",
        "mecanum.estimation.wpilib",
    }
    assert not reached & forbidden
    assert not _closure(import_graph(), "mecanum.estimation.registry") - {"mecanum.errors"}


def test_each_estimator_name_is_spelled_in_one_source_file() -> None:
    # the sections "kalman" and "wpilib" and the rectification field "symptomatic" share
    # their estimator's name; what is checked is the string literal, so they are exempt
    shared = {"kalman", "wpilib", "symptomatic"}
    for name in sorted(set(registry.ESTIMATORS) - shared):
        pattern = re.compile(rf"""(["']){re.escape(name)}\1""")
        where = [p.name for p in MODULES.values() if pattern.search(p.read_text("utf-8"))]
        assert where == ["registry.py"], (name, where)


def test_kernel_cache_key_covers_only_the_kernel_modules(tmp_path: Path) -> None:
    root = tmp_path / "mecanum"
    shutil.copytree(SRC, root, ignore=shutil.ignore_patterns("__pycache__"))
    names = {p.relative_to(root).as_posix() for p in _jit.kernel_sources(root)}
    assert {"sim.py", "layout.py", "estimation/kalman.py", "control/servo.py"} <= names
    assert not {"cli.py", "report/figures.py", "scenario.py", "params.py"} & names
    key = _jit.source_hash(root)
    (root / "report" / "figures.py").write_text("# edited\n", encoding="utf-8")
    assert _jit.source_hash(root) == key  # a plot edit keeps the compiled kernels
    k = root / "estimation" / "ring.py"
    k.write_text(k.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    assert _jit.source_hash(root) != key


@pytest.mark.parametrize("module", sorted(MODULES))
def test_compiled_modules_are_in_the_cache_key(module: str) -> None:
    text = MODULES[module].read_text("utf-8")
    if "@njit" in text or "@overload" in text:
        assert MODULES[module] in _jit.kernel_sources(), module


def test_log_columns_and_units_come_from_one_layout() -> None:
    n_corr = len(layout.LOG_CORRECTION_COLUMNS)
    n_enc = len(layout.LOG_ENCODER_COLUMNS)
    assert (
        layout.LOG_WIDTH == len(layout.LOG_COLUMNS) == 10 + 4 * len(layout.Wheel) + n_corr + n_enc
    )
    assert layout.LOG_COLUMNS[layout.Log.C_X : layout.Log.C_THETA + 1] == ["c_x", "c_y", "c_theta"]
    assert layout.LOG_COLUMNS[layout.Log.ENC :] == ["enc1", "enc2", "enc3", "enc4"]
    assert set(layout.LOG_UNITS) == set(layout.LOG_COLUMNS)
    assert layout.LOG_COLUMNS[layout.Log.X_EST] == "x_est"
    for c in range(4):
        for f in layout.Wheel:
            col = layout.LOG_COLUMNS[layout.wheel_column(c, f)]
            assert col.startswith(f.name.lower().split("_")[0]) and str(c + 1) in col
    assert layout.LOG_UNITS["tau3"] == "N·m" and layout.LOG_UNITS["theta_true"] == "rad"
