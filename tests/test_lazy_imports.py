"""Every lazy import says why (issue: "Keep an import lazy only where the module is heavy,
and say so beside it").

Every module under uavbench/ is parsed with :mod:`ast`; an import statement inside a
function or method body (at any depth: under an ``if``, a ``try``, a nested function) is
*lazy*. A lazy import passes when a comment containing the word ``lazy`` gives its reason:

* on the statement's first line (``import ray  # lazy: ray is an optional extra``), or
* on the line directly above it (``# lazy: matplotlib is heavy``, or ``try:  # lazy: ...``),
  or
* it directly follows, in the same body, a lazy import that passes (one comment covers a
  run of imports, blank lines between them included: ``from matplotlib... import A`` then
  ``from .report.figures import B`` under one ``# lazy:`` line).

A module listed in :data:`LAZY_MODULES` (with the reason for the whole module) is not
checked. Module-level imports, ``if TYPE_CHECKING:`` blocks included, are not lazy.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

from conftest import write_file as _write

import uavbench

CORE = Path(uavbench.__file__).resolve().parent

LAZY_MODULES: dict[str, str] = {}
"""Modules (path relative to the package, posix) whose lazy imports need no comment each,
with the reason for the whole module; at most 2. None today: the command line
(uavbench/cli.py) imports the core at the top (``--help`` and ``list`` start ~0.07 s
later, measured) and keeps lazy only the report package, each with its own comment."""

REASON = re.compile(r"\blazy\b", re.IGNORECASE)

_SCOPES = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)
_IMPORTS = (ast.Import, ast.ImportFrom)


def _reason_lines(source: str) -> set[int]:
    """The line numbers that hold a comment containing ``lazy`` (comments only: the word
    in a string or a name does not count)."""
    lines = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and REASON.search(tok.string):
            lines.add(tok.start[0])
    return lines


def _bodies(node: ast.AST):
    """The statement lists directly under ``node`` (body, orelse, finalbody, handlers' and
    match cases' bodies)."""
    for name in ("body", "orelse", "finalbody"):
        stmts = getattr(node, name, None)
        if isinstance(stmts, list) and stmts and isinstance(stmts[0], ast.stmt):
            yield stmts
    for sub in (*getattr(node, "handlers", ()), *getattr(node, "cases", ())):
        yield sub.body


def unexplained_lazy_imports(source: str, filename: str = "<module>") -> list[int]:
    """The first-line numbers of the lazy imports in ``source`` that give no reason."""
    tree = ast.parse(source, filename=filename)
    reasons = _reason_lines(source)
    found: list[int] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        in_function = in_function or isinstance(node, _SCOPES)
        if in_function:
            for stmts in _bodies(node):
                covered = False  # the previous statement was an explained import
                for stmt in stmts:
                    if not isinstance(stmt, _IMPORTS):
                        covered = False
                        continue
                    line = stmt.lineno
                    covered = covered or line in reasons or line - 1 in reasons
                    if not covered:
                        found.append(line)
        for child in ast.iter_child_nodes(node):
            visit(child, in_function)

    visit(tree, False)
    return sorted(set(found))


def lazy_violations(root: Path, package: str, modules: dict[str, str] | None = None):
    """``"package/file:line import ..."`` for each unexplained lazy import of a module under
    ``root``, the ``modules`` (relative posix paths) left out."""
    modules = modules or {}
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in modules:
            continue
        source = path.read_text(encoding="utf-8")
        text = source.splitlines()
        for line in unexplained_lazy_imports(source, str(path)):
            out.append(f"{package}/{rel}:{line} {text[line - 1].strip()}")
    return out


def test_every_lazy_import_says_why():
    broken = lazy_violations(CORE, "uavbench", LAZY_MODULES)
    assert not broken, (
        f"{len(broken)} import(s) inside a function give no reason: move each to the "
        "module's top, or keep it lazy with a '# lazy: why' comment on its line or the "
        "line above (only a heavy or optional package, or one that would close an import "
        "circle):\n  " + "\n  ".join(broken)
    )


def test_lazy_modules_are_few_and_needed():
    assert len(LAZY_MODULES) <= 2, "at most 2 modules exempt as a whole"
    for rel, reason in LAZY_MODULES.items():
        path = CORE / rel
        assert path.is_file(), f"LAZY_MODULES names uavbench/{rel}, which does not exist"
        assert reason.strip(), f"LAZY_MODULES uavbench/{rel} gives no reason"
        assert unexplained_lazy_imports(path.read_text(encoding="utf-8")), (
            f"uavbench/{rel} has no unexplained lazy import left: drop it from LAZY_MODULES"
        )


def test_the_scan_reaches_the_package():
    checked = {p.relative_to(CORE).as_posix() for p in CORE.rglob("*.py")}
    for expected in ("cli.py", "__init__.py", "runner.py", "jobs.py"):
        assert expected in checked, f"uavbench/{expected} was not checked"
    assert any(c.startswith("report/") for c in checked), "uavbench/report/ was not checked"


def test_checker_catches_planted_unexplained_imports(tmp_path):
    root = tmp_path / "fakepkg"
    _write(root, "__init__.py", "import os\n")
    _write(root, "top.py", "import json\nif True:\n    import sys\n")  # module level: fine
    _write(root, "bare.py", "def f():\n    import signal\n    return signal\n")
    _write(
        root,
        "explained.py",
        "def f():\n"
        "    import ray  # lazy: ray is heavy\n"
        "    # Lazy: matplotlib is heavy\n"
        "    from matplotlib.figure import (\n"
        "        Figure,\n"
        "    )\n"
        "\n"
        "    from .report import draw  # (one comment covers the run)\n"
        "    x = 1\n"
        "    import time\n"  # after a statement: needs its own reason
        "    return ray, Figure, draw, time, x\n",
    )
    _write(
        root,
        "method.py",
        "class A:\n"
        "    def m(self):\n"
        "        try:  # lazy: an optional extra\n"
        "            import casadi\n"
        "        except ImportError:\n"
        "            import math\n"
        "        return 'lazy'\n"  # a string is no reason
        "    def n(self):\n"
        '        s = "# lazy"\n'
        "        from . import top\n"
        "        def inner():\n"
        "            from .bare import f  # a reason without the word\n"
        "        return s, top, inner, lambda: __import__('x')\n",
    )
    _write(root, "multi.py", "def f():\n    from os import (  # lazy: why\n        path,\n    )\n")
    _write(root, "sub/deep.py", "async def g():\n    with open('x'):\n        import csv\n")

    broken = lazy_violations(root, "fakepkg")
    assert broken == [
        "fakepkg/bare.py:2 import signal",
        "fakepkg/explained.py:10 import time",
        "fakepkg/method.py:6 import math",
        "fakepkg/method.py:10 from . import top",
        "fakepkg/method.py:12 from .bare import f  # a reason without the word",
        "fakepkg/sub/deep.py:3 import csv",
    ], broken
    left = lazy_violations(root, "fakepkg", {"method.py": "test", "sub/deep.py": "test"})
    assert left == ["fakepkg/bare.py:2 import signal", "fakepkg/explained.py:10 import time"]

    _write(root, "bare.py", "def f():\n    import signal  # lazy: explained now\n")
    _write(root, "explained.py", "def f():\n    # lazy: explained now\n    import time\n")
    assert lazy_violations(root, "fakepkg", {"method.py": "", "sub/deep.py": ""}) == []
