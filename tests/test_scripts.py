"""The reproducibility scripts are valid bash and name real experiments and methods."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from uavbench.jobs import load_profile
from uavbench.registry import METHODS

SCRIPTS = sorted((Path(__file__).parents[1] / "scripts").glob("*.sh"))


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_script_is_valid_and_names_real_things(path):
    subprocess.run(["bash", "-n", str(path)], check=True)
    text = path.read_text()
    experiments = {e["name"] for e in load_profile("paper")["experiments"]}
    for names in re.findall(r"--experiments (\S+)", text):
        for name in names.split(","):
            assert name in experiments, name
    for name in re.findall(r"--methods (\S+)", text):
        assert name in METHODS, name


def test_every_method_and_experiment_has_a_script():
    names = {p.stem for p in SCRIPTS}
    for method in METHODS:
        assert f"method_{method}" in names, method
    text = " ".join(p.read_text() for p in SCRIPTS)
    for exp in load_profile("paper")["experiments"]:
        assert f"--experiments {exp['name']}" in text, exp["name"]


def test_the_whole_profile_script_runs_every_experiment_once():
    text = (Path(__file__).parents[1] / "scripts" / "paper_profile.sh").read_text()
    steps = [names.split(",") for names in re.findall(r"--experiments (\S+)", text)]
    assert steps[-1] == ["tune"]  # its tunings would otherwise run before every other job
    named = [name for step in steps for name in step]
    assert sorted(named) == sorted(e["name"] for e in load_profile("paper")["experiments"])


def test_readme_names_every_script():
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    section = readme.split("## Reproducing the paper", 1)[1].split("\n## ", 1)[0]
    listed = set(re.findall(r"`((?:table|fig)_[\w-]+\.sh)`", section))
    assert listed == {p.name for p in SCRIPTS if p.name.startswith(("table_", "fig_"))}
