"""The README's examples work: its Python API block runs, and every ``python -m uavbench``
command it or docs/ show (in a code block or inline) names a real subcommand with real
options."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

from uavbench.cli import build_parser

README = (Path(__file__).parents[1] / "README.md").read_text()
DOCS = Path(__file__).parents[1] / "docs"


def _blocks(*langs: str) -> list[str]:
    """The code blocks whose fence names one of ``langs`` ("" for a bare fence)."""
    blocks, current, lang = [], None, None
    for line in README.splitlines():
        if line.startswith("```"):
            if current is None:
                current, lang = [], line[3:].strip()
            else:
                if lang in langs:
                    blocks.append("\n".join(current) + "\n")
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(name)
    return None


def _commands() -> list[tuple[list[str], str]]:
    """(subcommand path, its options text) of every ``python -m uavbench`` line in a
    README code block (continuation lines, indented and starting with ``[``, joined on)
    and of every inline ``python -m uavbench ...`` in the README and docs/."""
    found = []
    for block in _blocks("bash", ""):
        lines = block.splitlines()
        for i, line in enumerate(lines):
            match = re.search(r"python -m uavbench ([a-z-]+)(?: (show))?(.*)", line)
            if not match:
                continue
            text = match.group(3).split("#")[0]
            for more in lines[i + 1 :]:
                if not more.lstrip().startswith("["):
                    break
                text += " " + more.split("#")[0]
            found.append(([match.group(1)] + ([match.group(2)] if match.group(2) else []), text))
    for doc in [README, *(p.read_text() for p in sorted(DOCS.glob("*.md")))]:
        for span in re.findall(r"`python -m uavbench ([^`]+)`", doc):
            words = span.split()
            path = words[:2] if words[:2] == ["scenario", "show"] else words[:1]
            found.append((path, " ".join(words[len(path) :])))
    return found


def test_python_api_block_runs():
    (block,) = _blocks("python")
    names: dict = {}
    exec(compile(block, "README.md", "exec"), names)  # noqa: S102 - the README's own code
    assert names["dep"].n_uavs == 4  # as its comment says
    assert names["m"].ee > 0 and names["res"].metrics.ee > 0
    assert names["plan"].positions.shape == (names["T"] + 1, names["M"], 2)
    assert isinstance(names["np"].zeros(1), np.ndarray)
    names["env"].close()


def test_every_readme_command_and_option_exists():
    commands = _commands()
    assert len(commands) >= 12  # the command-line block alone has 12
    parser = build_parser()
    for path, text in commands:
        sub = parser
        for name in path:
            sub = _subparser(sub, name)
            assert sub is not None, f"README names an unknown command: {' '.join(path)}"
        known = {opt for action in sub._actions for opt in action.option_strings}
        for option in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", text):
            assert option in known, f"`{' '.join(path)}` has no {option} (README)"


def test_ci_runs_exactly_the_readmes_test_command():
    """`.ci/run` ends with the README's quick-start command 2, word for word."""
    command_2 = README.split("# 2. install and run the tests\n", 1)[1].splitlines()[0]
    ci_run = Path(__file__).parents[1] / ".ci" / "run"
    ci_lines = [line for line in ci_run.read_text().splitlines() if line.strip()]
    assert ci_lines[-1] == command_2


def test_every_run_and_scenario_the_docs_name_exists():
    """A command that fails as typed is worse than none: every method a `run` names is a
    registered method or a profile label (`uavbench.labels`), and every `--scenario`
    or `scenario show` argument a shipped scenario (or a placeholder in capitals; the hard
    set's instances are shipped as `hard/<name>`)."""
    import uavbench as ub
    from uavbench.labels import profile_labels
    from uavbench.scenario import SCENARIO_DIR

    runnable = set(ub.methods()) | set(profile_labels())
    hard = {f"hard/{p.stem}" for p in (SCENARIO_DIR / "hard").glob("hard-*.yaml")}
    scenarios = set(ub.available_scenarios()) | hard
    checked = 0
    for path, text in _commands():
        words = text.split()
        if path == ["run"] and words and not words[0].startswith("-"):
            for name in words[0].split("|"):
                assert name in runnable, f"`run {name}` (docs): no such method or label"
                checked += 1
        if path == ["scenario", "show"] and words:
            assert words[0] in scenarios, f"`scenario show {words[0]}` (docs): no such scenario"
        for i, word in enumerate(words[:-1]):
            if word == "--scenario" and not words[i + 1].isupper():
                name = words[i + 1]
                assert name in scenarios, f"`--scenario {name}` (docs): no such scenario"
                checked += 1
    assert checked >= 5, checked
