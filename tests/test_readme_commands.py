"""Every command in the README runs as typed: each fenced block marked by a
``<!-- runnable -->`` line directly above it is run line by line, in order, in a fresh
folder (later lines may use the files earlier ones wrote), and every command must exit 0.
Blocks that are not marked (the Quick start's installs, the synopsis with its ``[...]``
optional parts and placeholders) are not run; the Quick start's commands are parsed."""

from __future__ import annotations

import glob
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from uavbench.cli import build_parser

README = (Path(__file__).parents[1] / "README.md").read_text()
MARKER = "<!-- runnable -->"
MAX_LINES = 250
TIMEOUT_S = 120
SHELL_SYNTAX = {"|", "||", "&&", ";", "&", ">", ">>", "<", "2>", "2>&1"}


def _runnable_blocks() -> list[list[str]]:
    """The lines of every fenced block whose opening fence has ``MARKER`` on the line
    directly above it."""
    lines = README.splitlines()
    blocks = []
    for i, line in enumerate(lines[:-1]):
        if line.strip() == MARKER:
            assert lines[i + 1].startswith("```"), (
                f"README line {i + 1}: {MARKER} not above a fence"
            )
            body = []
            for more in lines[i + 2 :]:
                if more.startswith("```"):
                    break
                body.append(more)
            else:
                raise AssertionError(f"README line {i + 1}: the runnable block is not closed")
            blocks.append(body)
    return blocks


def _commands(block: list[str]) -> list[list[str]]:
    """The block's commands as words: ``\\`` continuation lines joined, ``#`` comments
    and blank lines dropped."""
    commands, pending = [], ""
    for line in block:
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        words = shlex.split(pending + line, comments=True)
        pending = ""
        if words:
            commands.append(words)
    assert not pending, f"a runnable block ends in a continuation line: {pending!r}"
    return commands


def _check_as_typed(words: list[str]) -> None:
    """A runnable line is one plain command: no synopsis syntax, no shell operators."""
    line = " ".join(words)
    assert not any(w.startswith("[") or w.endswith("]") for w in words), (
        f"`{line}`: `[...]` is synopsis syntax, not runnable as typed"
    )
    assert not SHELL_SYNTAX & set(words), f"`{line}`: shell operators are not run here"
    placeholders = [w for w in words if re.fullmatch(r"[A-Z][A-Z0-9_]*(\.[a-z]+)?", w)]
    assert not placeholders, f"`{line}`: placeholders {placeholders}"


def _expand(words: list[str], cwd: Path) -> list[str]:
    """As bash does: ``python`` is this interpreter, and a word with ``*``/``?`` is
    replaced by its sorted matches in ``cwd`` (kept as is when nothing matches)."""
    out = [sys.executable if words[0] == "python" else words[0]]
    for word in words[1:]:
        matches = sorted(glob.glob(word, root_dir=cwd)) if glob.has_magic(word) else []
        out.extend(matches or [word])
    return out


def test_readme_is_at_most_250_lines():
    n = len(README.splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines, at most {MAX_LINES}"


def test_runnable_blocks_are_runnable_as_typed():
    blocks = _runnable_blocks()
    assert blocks, f"README has no block marked {MARKER}"
    for block in blocks:
        for words in _commands(block):
            _check_as_typed(words)


def test_every_runnable_readme_command_runs(tmp_path):
    env = os.environ.copy()
    ran = 0
    for b, block in enumerate(_runnable_blocks()):
        cwd = tmp_path / f"block{b}"  # a fresh folder per block, never the checkout
        cwd.mkdir()
        for words in _commands(block):
            typed = " ".join(words)  # as typed, less comments
            try:
                done = subprocess.run(
                    _expand(words, cwd),
                    cwd=cwd,
                    env=env,
                    stdin=subprocess.DEVNULL,
                    capture_output=True,
                    text=True,
                    timeout=TIMEOUT_S,
                )
            except subprocess.TimeoutExpired:
                raise AssertionError(f"README command `{typed}` ran past {TIMEOUT_S} s") from None
            assert done.returncode == 0, (
                f"README command `{typed}` exited {done.returncode}\n"
                f"--- stderr\n{done.stderr[-3000:]}\n--- stdout\n{done.stdout[-2000:]}"
            )
            ran += 1
    assert ran >= 4, f"only {ran} runnable README commands ran"


def test_quick_start_commands_parse():
    """The Quick start is not run (it installs packages and runs for minutes), but each
    of its ``python -m uavbench`` commands parses, and the rest is pip or pytest."""
    section = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = section.split("```bash\n", 1)[1].split("```", 1)[0]
    parser = build_parser()
    parsed = 0
    for words in _commands(block.splitlines()):
        parts, part = [], []
        for word in words + ["&&"]:
            if word == "&&":
                parts.append(part)
                part = []
            else:
                part.append(word)
        for part in parts:
            if part[:3] == ["python", "-m", "uavbench"]:
                parser.parse_args(part[3:])  # exits (SystemExit 2) on a bad command
                parsed += 1
            else:
                assert part[:2] == ["pip", "install"] or part[:3] == ["python", "-m", "pytest"], (
                    f"Quick start: unexpected command `{shlex.join(part)}`"
                )
    assert parsed >= 1  # run-all
