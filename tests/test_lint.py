"""The code keeps its own rules: ruff (pyflakes, pycodestyle, isort, bugbear, imports at the top;
``[tool.ruff]`` in pyproject.toml) finds nothing, and every lazy import says why."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", str(ROOT)], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_lazy_import_says_why():
    """A ``# noqa: PLC0415`` (an import inside a function) carries its reason in parentheses."""
    bare = []
    for path in sorted((ROOT / "lca_ros").rglob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if "noqa: PLC0415" in line and not re.search(r"noqa: PLC0415\s+\(.+\)", line):
                bare.append(f"{path.relative_to(ROOT)}:{i}")
    assert not bare, bare
