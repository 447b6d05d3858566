"""Public docstrings say what the code takes: numpydoc Parameters match the signatures.

numpydoc's own validator (the reference implementation of the format) checks every public
function and method of the packages whose docstring has a Parameters section: each
parameter of the signature is documented (PR01) and each documented one exists (PR02).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest
from numpydoc.validate import validate

PACKAGES = tuple(
    f"fleetsync.{p}"
    for p in ("geometry", "planner", "coordination", "following", "verify", "mission", "web")
)


def _public_callables() -> list[str]:
    found = []
    for package in PACKAGES:
        root = importlib.import_module(package)
        modules = [root.__name__] + [
            info.name for info in pkgutil.walk_packages(root.__path__, f"{package}.")
        ]
        for name in modules:
            module = importlib.import_module(name)
            for attr, obj in vars(module).items():
                if attr.startswith("_") or getattr(obj, "__module__", None) != name:
                    continue
                if inspect.isfunction(obj):
                    found.append((f"{name}.{attr}", obj))
                elif inspect.isclass(obj):
                    found.append((f"{name}.{attr}", obj))
                    for meth_name, meth in vars(obj).items():
                        if not meth_name.startswith("_") and inspect.isfunction(meth):
                            found.append((f"{name}.{attr}.{meth_name}", meth))
    return sorted(path for path, obj in found if "Parameters\n--" in (inspect.getdoc(obj) or ""))


DOCUMENTED = _public_callables()


def test_the_scan_finds_the_public_api():
    # a scan that found nothing would pass every parametrised test below
    assert len(DOCUMENTED) > 50
    assert "fleetsync.planner.solve.plan" in DOCUMENTED
    assert any(p.startswith("fleetsync.geometry.") for p in DOCUMENTED)


@pytest.mark.parametrize("path", DOCUMENTED)
def test_parameters_section_matches_the_signature(path):
    errors = [
        f"{code}: {msg}" for code, msg in validate(path)["errors"] if code in ("PR01", "PR02")
    ]
    assert not errors, f"{path}: " + "; ".join(errors)
