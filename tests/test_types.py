"""The type check of formulations/ (mypy, configured in pyproject.toml's [tool.mypy]).

Part of the test command so that CI runs it: every function of formulations/
is annotated (``disallow_untyped_defs``) and the annotations are consistent.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_formulations_is_clean() -> None:
    # ~25 s cold on 2 shared cores, a few seconds with mypy's cache; 300 s is a hang.
    run = subprocess.run([sys.executable, "-m", "mypy", "formulations"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
