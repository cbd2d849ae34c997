"""Every mistake is caught before any work starts: one line on stderr naming the option,
profile field or parameter, exit status 2, and nothing written to the store."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import uavbench as ub
from uavbench.cli import main
from uavbench.params import PLAUSIBLE_RANGES
from uavbench.scenario import ScenarioError

PROFILE = "name: t\nexperiments: [{name: a, methods: %s, scenarios: %s}]\n"


def _profile(tmp_path, methods="[loiter]", scenarios="[tiny]", extra=""):
    path = tmp_path / "p.yaml"
    path.write_text(extra + PROFILE % (methods, scenarios))
    return str(path)


def _scenario(tmp_path, **changes):
    with open(_tiny_path()) as fh:
        raw = yaml.safe_load(fh)
    for key, value in changes.items():
        if key.startswith("system__"):
            raw.setdefault("system", {})[key[8:]] = value
        else:
            raw[key] = value
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def _tiny_path():
    from importlib import resources

    return str(resources.files("uavbench.scenarios").joinpath("tiny.yaml"))


CASES = [
    (["run", "loiter", "--scenario", "tiny", "--seed", "-1"], "--seed must be an integer from 0"),
    (["run", "loiter", "--scenario", "tiny", "--n-uavs", "0"], "n_uavs must be between 1"),
    (["run", "loiter", "--scenario", "tiny", "--n-uavs", "999"], "K = 40 users, got 999"),
    (["run", "gpso", "--scenario", "tiny", "--config", "n_particles=abc"], "n_particles"),
    (["run", "gpso", "--scenario", "tiny", "--config", "n_particles=-5"], "integer >= 1"),
    (["run", "gpso", "--scenario", "tiny", "--config", "n_particles=2.5"], "got 2.5"),
    (["run", "gpso", "--scenario", "tiny", "--config", "iterations=0"], "iterations"),
    (["run", "matd3", "--scenario", "tiny", "--config", "init=bogus"], "init must be one of"),
    (["run", "matd3", "--scenario", "tiny", "--config", "episodes=-1"], "episodes"),
    (["run", "gpso", "--scenario", "tiny", "--config", "bogus=1"], "unknown setting"),
    (["run", "gpso", "--scenario", "tiny", "--budget", "nope"], "unknown budget 'nope'"),
    (["run", "nope", "--scenario", "tiny"], "unknown method 'nope'"),
    (["run", "loiter", "--scenario", "nope"], "unknown scenario 'nope'"),
    (["run", "gpso", "--scenario", "tiny", "--config", "w={a"], "'{a' is not a YAML value"),
    (["bound", "tiny", "--jobs", "0"], "--jobs must be >= 1"),
    (["report", "/nonexistent/store"], "no results store here"),
]


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(c[0][:4]) for c in CASES])
def test_cli_mistakes_are_one_line_and_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "store"
    extra = ["--out", str(out)] if argv[0] == "run" else []
    assert main(argv + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("uavbench: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not (out / "runs").exists() or not any((out / "runs").iterdir())


PROFILE_CASES = [
    ({"scenarios": "[nope]"}, "unknown scenario 'nope'"),
    ({"extra": "budget: huge\n"}, "unknown budget 'huge'"),
    ({"methods": "[{method: gpso, config: {n_particles: -5}}]"}, "a/gpso/tiny/seed0: gpso"),
    ({"scenarios": "[{scenario: tiny, overrides: {system: {bogus: 1}}}]"}, "unknown key"),
    (
        {"scenarios": "[{scenario: tiny, overrides: {system: {p_max_dbm: 1000}}}]"},
        "system.p_max_dbm = 1000 is outside its plausible range",
    ),
    ({"scenarios": "[{scenario: tiny, n_uavs: 41}]"}, "K = 40 users, got 41"),
    ({"scenarios": "[{scenario: tiny, overrides: {uavs: {count: 99}}}]"}, "uavs.count = 99"),
    (
        {"methods": "[{method: matd3, config: {train_scenario: nope}}]"},
        "train_scenario 'nope'",
    ),
    ({"methods": "[{method: loiter, label: 7}]"}, "methods[0].label must be a name, got 7"),
    ({"scenarios": "[{scenario: tiny, label: 7}]"}, "scenarios[0].label must be a name, got 7"),
    (
        {"methods": "[loiter], method_config: {loiter: 5}"},
        "method_config must map method names to configs (mappings)",
    ),
]


@pytest.mark.parametrize("kwargs, message", PROFILE_CASES)
def test_profile_mistakes_stop_run_all_before_any_job(kwargs, message, tmp_path, capsys):
    out = tmp_path / "store"
    argv = ["run-all", "--profile", _profile(tmp_path, **kwargs), "--out", str(out)]
    assert main(argv + ["--no-report", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--jobs", "0", "--jobs must be >= 1, got 0"),
        ("--jobs", "-3", "--jobs must be >= 1, got -3"),
        ("--seeds", "x", "--seeds expects comma-separated integers, got 'x'"),
        ("--experiments", "nope", "has no experiment 'nope'"),
        ("--methods", "loiter,nosuch", "--methods: nosuch not in the selected experiments"),
        ("--scenarios", "tiny,nope", "--scenarios: nope not in the selected experiments"),
        ("--seeds", "0,9", "--seeds: 9 not in the selected experiments"),
        ("--methods", "", "--methods expects a comma-separated list, got ''"),
    ],
)
def test_run_all_options_are_checked(option, value, message, tmp_path, capsys):
    argv = ["run-all", "--profile", _profile(tmp_path), "--out", str(tmp_path / "s"), option, value]
    assert main(argv + ["--no-report", "--no-progress"]) == 2
    assert message in capsys.readouterr().err


def test_filesystem_problems_are_one_line(tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    argv = ["run", "loiter", "--scenario", "tiny", "--out", str(blocker / "sub")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"cannot use {blocker / 'sub'}" in err and err.count("\n") == 1
    assert main(["deploy", "tiny", "--plot", str(blocker / "map.png")]) == 2
    err = capsys.readouterr().err
    assert f"cannot use {blocker}" in err and ".tmp" not in err, err  # not the temp file
    assert err.count("\n") == 1


def test_a_runtime_error_keeps_its_traceback(monkeypatch):
    """Only user errors become one line; an internal bug is not hidden."""
    import uavbench.cli as cli

    def boom(args):
        raise RuntimeError("internal")

    monkeypatch.setattr(cli, "cmd_list", boom)
    with pytest.raises(RuntimeError, match="internal"):
        cli.main(["list"])


# --------------------------------------------------------------------------- physical ranges


@pytest.mark.parametrize("name", sorted(PLAUSIBLE_RANGES))
def test_values_outside_the_plausible_range_are_refused(name):
    lo, hi = PLAUSIBLE_RANGES[name]
    too_big = hi * 10 if hi > 0 else hi + 10
    overrides = {"system": {name: too_big}}
    if name == "altitude_m":
        overrides = {"altitude_m": too_big}
    elif name == "slot_s":
        overrides = {"episode": {"slot_s": too_big}}
    elif name == "n_slots":
        overrides = {"episode": {"slots": int(too_big)}}
    elif name == "loss_los_db":  # keep LoS <= NLoS, a check of its own
        overrides = {"system": {name: too_big, "loss_nlos_db": too_big}}
    with pytest.raises(ScenarioError, match=f"{name} = .* plausible range"):
        ub.load_scenario("tiny", overrides=overrides)


@settings(max_examples=40, deadline=None)
@given(frac=st.floats(0.0, 1.0))
def test_values_inside_the_plausible_range_load(frac):
    lo, hi = PLAUSIBLE_RANGES["p_max_dbm"]
    sc = ub.load_scenario("tiny", overrides={"system": {"p_max_dbm": lo + frac * (hi - lo)}})
    assert math.isfinite(sc.params.p_max_w)


def test_allow_unphysical_runs_it_anyway(tmp_path):
    path = _scenario(tmp_path, allow_unphysical=True, system__p_max_dbm=60.0)
    assert ub.load_scenario(path).params.p_max_dbm == 60.0
    with pytest.raises(ScenarioError, match="allow_unphysical must be true or false"):
        ub.load_scenario(_scenario(tmp_path, allow_unphysical="yes"))


def test_a_noise_power_that_overflows_is_refused_even_when_unphysical(tmp_path):
    path = _scenario(tmp_path, allow_unphysical=True, system__noise_dbm=10000.0)
    with pytest.raises(ScenarioError, match="not representable in watts"):
        ub.load_scenario(path)


def test_binary_scenario_and_profile_files_are_named(tmp_path, capsys):
    blob = tmp_path / "blob.yaml"
    blob.write_bytes(b"\xff\xfe\x00binary")
    assert main(["scenario", "show", str(blob)]) == 2
    assert f"{blob}: not a UTF-8 text file" in capsys.readouterr().err
    assert main(["run-all", "--profile", str(blob), "--out", str(tmp_path / "s")]) == 2
    assert f"{blob}: not a UTF-8 text file" in capsys.readouterr().err


def test_every_shipped_scenario_is_plausible():
    """Every shipped scenario loads with the plausibility checks on: none opts out."""
    import yaml

    from uavbench.scenario import SCENARIO_DIR

    for name in ub.available_scenarios():
        assert np.isfinite(ub.load_scenario(name).params.p_max_w), name
        raw = yaml.safe_load((SCENARIO_DIR / f"{name}.yaml").read_text())
        assert not raw.get("allow_unphysical"), f"{name} opts out of the plausibility checks"
