"""Lint and format (STYLE: ruff for both), checked on every test run when ruff is installed."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HAS_RUFF = importlib.util.find_spec("ruff") is not None  # this interpreter's, venv or not


@pytest.mark.skipif(not HAS_RUFF, reason="ruff is not installed (pip install -e '.[dev]')")
@pytest.mark.parametrize("command", [["check"], ["format", "--check"]])
def test_ruff(command):
    ruff = [sys.executable, "-m", "ruff"]
    out = subprocess.run([*ruff, *command, "."], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, f"ruff {' '.join(command)}:\n{out.stdout}{out.stderr}"


MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 80
SOURCE_DIRS = ("uavbench", "baselines", "learners")


def size_violations(root: Path, dirs=SOURCE_DIRS) -> list[str]:
    """``"path: N lines"`` for each source file over :data:`MAX_FILE_LINES` and
    ``"path:line name: N lines"`` for each function (or method) over
    :data:`MAX_FUNCTION_LINES`, from ``def`` to its last line (STYLE)."""
    import ast

    found = []
    for folder in dirs:
        for path in sorted((root / folder).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            rel = path.relative_to(root).as_posix()
            if len(text.splitlines()) > MAX_FILE_LINES:
                found.append(f"{rel}: {len(text.splitlines())} lines")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        found.append(f"{rel}:{node.lineno} {node.name}: {n} lines")
    return found


def test_no_long_files_or_functions():
    broken = size_violations(REPO)
    assert not broken, "split these (STYLE: files <= 700 lines, functions <= 80):\n  " + (
        "\n  ".join(broken)
    )


def test_size_check_catches_a_long_function(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "long.py").write_text(f"def f():\n{body}\n\ndef g():\n    return 1\n")
    (tmp_path / "pkg" / "big.py").write_text("x = 1\n" * (MAX_FILE_LINES + 1))
    assert size_violations(tmp_path, ("pkg",)) == [
        f"pkg/big.py: {MAX_FILE_LINES + 1} lines",
        f"pkg/long.py:1 f: {MAX_FUNCTION_LINES + 1} lines",
    ]
