"""fleetsync.verify exports its certificates, option objects and result types lazily."""

from __future__ import annotations

import subprocess
import sys

import fleetsync.verify as verify


def test_every_exported_name_resolves_to_its_home_module() -> None:
    assert sorted(verify.__all__) == sorted(verify._HOME)
    for name in verify.__all__:
        obj = getattr(verify, name)
        assert obj.__module__ == f"fleetsync.verify.{verify._HOME[name]}", name


def test_importing_the_plan_check_does_not_load_the_sdp_engines() -> None:
    code = (
        "import sys, fleetsync.verify.plan_check; "
        "print(any(m.startswith('fleetsync.verify.sdp') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
