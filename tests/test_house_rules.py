"""House rules a script can check (CONTRIBUTING.md, "Style"): small functions, narrow signatures.

radon's cyclomatic complexity (McCabe) of every function of the installed package is at most
25, and no function takes more than 10 parameters (``self`` and ``cls`` not counted): a wider
signature is an option object with one argument check. numba kernels are held to the same
rule; dataclass constructors, which take one parameter per field, are not functions here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from radon.complexity import cc_visit

import fleetsync

MAX_COMPLEXITY = 25
MAX_PARAMETERS = 10
PACKAGE = Path(fleetsync.__file__).parent
#: each subpackage is a symbolic link (pyproject.toml), which Path.rglob does not follow
SOURCES = sorted(
    p
    for top in (PACKAGE, *(d for d in PACKAGE.iterdir() if d.is_dir()))
    for p in (top.glob("*.py") if top == PACKAGE else top.resolve().rglob("*.py"))
)


def _relative(path: Path) -> str:
    return str(path.relative_to(PACKAGE.resolve().parent))


def test_the_scan_sees_every_package():
    packages = {_relative(p).split("/")[0] for p in SOURCES}
    assert {
        "planner",
        "mission",
        "verify",
        "web",
        "geometry",
        "coordination",
        "following",
    } <= packages


@pytest.mark.parametrize("path", SOURCES, ids=_relative)
def test_no_function_is_too_complex(path):
    blocks = [b for b in cc_visit(path.read_text()) if b.complexity > MAX_COMPLEXITY]
    assert not blocks, [f"{b.name} (line {b.lineno}): {b.complexity}" for b in blocks]


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = node.args
    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return len([n for n in names if n not in ("self", "cls")])


@pytest.mark.parametrize("path", SOURCES, ids=_relative)
def test_no_function_takes_more_than_ten_parameters(path):
    wide = [
        f"{node.name} (line {node.lineno}): {_parameters(node)}"
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and _parameters(node) > MAX_PARAMETERS
    ]
    assert not wide, wide
