"""matplotlib is an extra (``mecanum[plots]``): only the figure-writing modules import it,
the commands that draw refuse in one line without it, and the rest runs."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

import pytest

from mecanum import cli

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "mecanum"

DRAWING = {"report/figures.py", "animate.py", "tune.py", "replay.py"}
"""The modules allowed to import matplotlib (tune and replay only inside their figure
functions)."""


def _imports_matplotlib(tree: ast.AST) -> list[ast.AST]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(
            a.name.split(".")[0] == "matplotlib" for a in node.names
        ):
            out.append(node)
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "matplotlib":
            out.append(node)
    return out


def test_only_the_drawing_modules_import_matplotlib() -> None:
    users = {
        p.relative_to(SRC).as_posix()
        for p in SRC.rglob("*.py")
        if _imports_matplotlib(ast.parse(p.read_text("utf-8")))
    }
    assert users == DRAWING
    # tune and replay import it only inside functions (their tables need no matplotlib)
    for name in ("tune.py", "replay.py"):
        tree = ast.parse((SRC / name).read_text("utf-8"))
        top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
        assert _imports_matplotlib(ast.Module(body=top, type_ignores=[])) == [], name


def test_matplotlib_is_an_extra_not_a_dependency() -> None:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    assert not any(d.startswith("matplotlib") for d in meta["dependencies"])
    assert any(d.startswith("matplotlib") for d in meta["optional-dependencies"]["plots"])
    readme = (ROOT / "README.md").read_text("utf-8")
    first_command = next(line for line in readme.splitlines() if "mecanum reproduce" in line)
    assert "plots" in first_command


@pytest.fixture
def no_matplotlib(monkeypatch):
    """matplotlib missing: blocked, and the modules that already imported it forgotten.

    python-control (the tests' independent check) imports matplotlib itself, so it is
    imported first: what is checked is that our drawing commands name the extra."""
    import control  # noqa: F401

    from mecanum import batch, scenario, sim  # noqa: F401

    for name in list(sys.modules):
        if name.split(".")[0] == "matplotlib" or name in (
            "mecanum.reproduce",
            "mecanum.report.figures",
            "mecanum.animate",
        ):
            monkeypatch.delitem(sys.modules, name)
    import mecanum.report

    monkeypatch.delattr(mecanum.report, "figures", raising=False)  # the loaded submodule
    monkeypatch.setitem(sys.modules, "matplotlib", None)


SHORT = """\
name = "short"

[timing]
duration = 1.0

[trajectory]
kind = "step"
target = [0.2, 0.0, 0.0]

[estimator]
kind = "symptomatic"
"""


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--out", "{out}"],
        ["animate", "{scenario}", "--out", "{out}.gif"],
        [
            "tune",
            "{scenario}",
            "--param",
            "rectification.lowpass_time_constant=1,2",
            "--over",
            "vision.period=1",
            "--out",
            "{out}",
        ],
    ],
)
def test_drawing_commands_without_matplotlib_name_the_extra(
    tmp_path, capsys, no_matplotlib, argv
) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    out = tmp_path / "out"
    code = cli.main([a.format(scenario=scenario, out=out) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "mecanum[plots]" in err[0], err
    assert not list(tmp_path.glob("out*"))


def test_python_control_is_not_a_run_time_dependency() -> None:
    """python-control requires matplotlib; the servo design uses SciPy, so neither is in the
    vehicle install (python-control is the tests' independent check and the ``analysis``
    extra's)."""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
    names = [d.split(";")[0].split(">")[0].strip() for d in meta["dependencies"]]
    assert set(names) == {"numpy", "scipy", "numba"}
    assert any(d.startswith("control") for d in meta["optional-dependencies"]["test"])
