"""The wheel a user installs: one package, ``fleetsync``, and a working command.

The wheel is built from this tree as ``pip wheel .`` builds it (in pip's own isolated build
environment), installed (not editable) into a fresh virtual environment, and run from there.
The environment sees the system's site-packages for the dependencies (CasADi, numba, ...;
installing them again would download half a gigabyte), but the wheel goes into its own
site-packages, which must then hold nothing but ``fleetsync`` and its dist-info.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.conftest import EXAMPLES, ROOT

# one worker builds the wheel once for the module: `pip wheel` writes the tree's build/ folder
pytestmark = pytest.mark.xdist_group("wheel")


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A virtual environment with the wheel of this tree installed; its root."""
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)],
        check=True,
        capture_output=True,
        cwd=tmp,
    )
    venv = tmp / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("fleetsync-*.whl")
    subprocess.run(
        [_python(venv), "-m", "pip", "install", "--no-deps", "-q", str(wheel)],
        check=True,
        capture_output=True,
    )
    return venv


def _python(venv: Path) -> str:
    return str(venv / "bin" / "python")


def _site_packages(venv: Path) -> Path:
    purelib = sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)})
    return Path(purelib)


def test_the_install_puts_only_fleetsync_into_site_packages(installed):
    ours = {
        p.name
        for p in _site_packages(installed).iterdir()
        if p.name not in ("__pycache__",)
        and not p.name.startswith(("pip", "_distutils_hack"))
        and not p.name.startswith(("setuptools", "pkg_resources", "distutils-precedence"))
    }
    assert ours == {"fleetsync", "fleetsync-0.1.0.dist-info"}, ours
    package = _site_packages(installed) / "fleetsync"
    # the subpackages arrive as folders, not as the links of the source tree
    for name in ("geometry", "planner", "coordination", "following", "verify", "mission", "web"):
        assert (package / name / "__init__.py").is_file() and not (package / name).is_symlink()
    assert (package / "mission" / "data" / "swap8.yaml").is_file()


def test_the_installed_package_is_the_one_imported(installed):
    code = "import fleetsync, fleetsync.planner, fleetsync.mission.cli; print(fleetsync.planner.__file__)"
    # run outside the source tree: `python -c` puts the working folder first on sys.path
    out = subprocess.run(
        [_python(installed), "-c", code], capture_output=True, text=True, check=True, cwd=installed
    )
    assert Path(out.stdout.strip()).is_relative_to(_site_packages(installed))
    for legacy in ("planner", "mission", "verify", "coordination", "web"):
        probe = subprocess.run(
            [_python(installed), "-c", f"import {legacy}"], capture_output=True, text=True,
            cwd=installed,
        )  # fmt: skip
        assert probe.returncode != 0, f"`import {legacy}` works: a top-level name is claimed"


def test_fleetsync_run_works_from_the_installed_wheel(installed, tmp_path):
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    out = tmp_path / "run"
    result = subprocess.run(
        [str(installed / "bin" / "fleetsync"), "run", str(EXAMPLES / "crazyflie5.yaml"), "-o", str(out)],
        capture_output=True, text=True, cwd=tmp_path, env=env,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    certificate = json.loads((out / "certificate.json").read_text())
    assert certificate["certified"] and certificate["chain_closed"]
    assert json.loads((out / "metrics.json").read_text())["flight_verdict"]["ok"]
