"""Lint as ROS Python packages test it.

ament_flake8's and ament_pep257's rules, checked by ruff (the rules and ignores are in ruff.toml).
"""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def findings() -> list[str]:
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(exe).exists():
        pytest.skip("ruff is not installed (requirements.txt installs it)")
    r = subprocess.run([exe, "check", "--no-cache", "--output-format", "concise", "."], cwd=ROOT,
                       capture_output=True, text=True)
    lines = [ln for ln in r.stdout.splitlines() if ": " in ln and not ln.startswith("Found")]
    assert r.returncode == 0 or lines, r.stderr
    return lines


@pytest.mark.parametrize("prefixes, what", [(("E", "W", "F"), "flake8 (pycodestyle, pyflakes)"),
                                            (("D",), "pep257 (docstrings)")])
def test_lint(findings, prefixes, what):
    found = [ln for ln in findings if ln.split(": ", 1)[1].startswith(prefixes)]
    assert not found, f"{what} found {len(found)} problem(s):\n" + "\n".join(found)
