"""The command's entry points: version, ``python -m trackan``, the console script."""

from __future__ import annotations

import subprocess
import sys

import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.cli import app

runner = CliRunner()


def _ok(args: list[str]) -> str:
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    return r.stdout


def test_version_and_module_entry() -> None:
    assert _ok(["--version"]).strip() == f"trackan {ta.__version__}"
    out = subprocess.run([sys.executable, "-m", "trackan", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == f"trackan {ta.__version__}"


def test_console_script_is_installed() -> None:
    import shutil

    exe = shutil.which("trackan")
    if exe is None:
        pytest.skip("the trackan console script is not on PATH (package not installed)")
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("trackan ")
